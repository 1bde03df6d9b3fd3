"""Benchmark: force allocation solve times along J-1-style trajectories.

Random actuator configurations (n = 4, m = 3 planar surge/sway/yaw rigs and n = 8, m = 6
spatial rigs), each driven along a smooth random pose trajectory with a smooth random reference
wrench w_ref = W(eta) f_gen (f_gen a smooth random force profile inside the bounds, so every
reference is feasible), sampled at 100 Hz. On every sample, in the same loop:

* ForceAllocator warm-started from its previous solution (the node's use) and cold;
* scipy SLSQP on the same cost (5) and constraints, warm-started from its previous solution
  and (every 10th sample) cold;
* the 2-norm QP baseline by OSQP (warm-started by OSQP itself);
* the slacked ForceAllocator, warm-started (for information).

Each call except OSQP's (which warm-starts from its own previous call) is repeated three times
with identical input and the fastest time is kept, so that preemption on a shared machine does
not masquerade as solver time; the single-shot ("raw") times are reported too.

Prints human-readable lines, then one JSON line with medians and 99th percentiles (us per
call) and the speed-up ratios. Run from the repository root:

    PYTHONPATH=src/reathm_common:src/reathm_allocation python bench/allocation.py [--quick]
"""
from __future__ import annotations

import argparse
import gc
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

try:
    from reathm_allocation.allocation import ForceAllocator
except ImportError:  # run from a checkout without PYTHONPATH
    root = Path(__file__).resolve().parents[1]
    sys.path[:0] = [str(root / "src" / "reathm_common"), str(root / "src" / "reathm_allocation")]
    from reathm_allocation.allocation import ForceAllocator
from reathm_allocation.baselines import QuadraticProgramAllocator, SlsqpAllocator
from reathm_allocation.kinematics import structure_matrix

F_MIN, F_MAX, F_PREF, ALPHA, C1, C2 = 1.0, 50.0, 10.0, 20.0, 0.1, 0.1     # J-2 section 4.1.4
SAMPLE_TIME = 0.01
COLD_SLSQP_EVERY = 10


def random_configuration(rng: np.random.Generator, cable_count: int, dof_count: int):
    """Exit points around the basin walls, anchors on the platform (crossing allowed)."""
    if dof_count == 3:
        angles = np.linspace(0, 2 * np.pi, cable_count, endpoint=False) + rng.uniform(0, 2 * np.pi)
        angles += rng.uniform(-0.3, 0.3, cable_count)
        radius = rng.uniform(3.0, 5.0, cable_count)
        exit_points = np.c_[radius * np.cos(angles), radius * np.sin(angles),
                            rng.uniform(-0.03, 0.03, cable_count)]
        anchor_angles = angles + rng.uniform(-0.6, 0.6, cable_count)
        anchors = np.c_[rng.uniform(0.2, 0.6) * np.cos(anchor_angles),
                        rng.uniform(0.2, 0.6) * np.sin(anchor_angles),
                        np.zeros(cable_count)]
        return exit_points, anchors, [0, 1, 5]
    corners = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)], float)
    exit_points = (corners[:cable_count]
                   * [rng.uniform(3, 5), rng.uniform(3, 5), rng.uniform(1.5, 2.5)]
                   + rng.uniform(-0.3, 0.3, (cable_count, 3)))
    anchors = corners[rng.permutation(8)[:cable_count]] * [rng.uniform(0.2, 0.5),
                                                           rng.uniform(0.2, 0.5),
                                                           rng.uniform(0.1, 0.3)]
    return exit_points, anchors, list(range(6))


def smooth_random(rng: np.random.Generator, steps: int, amplitudes) -> np.ndarray:
    """Sum of three random sines per channel (0.05-0.5 Hz), shape (steps, channels)."""
    time_axis = np.arange(steps) * SAMPLE_TIME
    signal = np.zeros((steps, len(amplitudes)))
    for channel, amplitude in enumerate(amplitudes):
        for _ in range(3):
            frequency = rng.uniform(0.05, 0.5)
            signal[:, channel] += amplitude / 3 * np.sin(2 * np.pi * frequency * time_axis
                                                         + rng.uniform(0, 2 * np.pi))
    return signal


def trajectory(rng: np.random.Generator, cable_count: int, dof_count: int, steps: int):
    exit_points, anchors, controlled = random_configuration(rng, cable_count, dof_count)
    if dof_count == 3:
        amplitudes = [0.3, 0.3, 0.0, 0.0, 0.0, 0.15]
    else:
        amplitudes = [0.3, 0.3, 0.1, 0.1, 0.1, 0.15]
    poses = smooth_random(rng, steps, amplitudes)
    forces = np.clip(25.0 + smooth_random(rng, steps, [20.0] * cable_count), 3.0, 45.0)
    for pose, force in zip(poses, forces):
        W = structure_matrix(pose, exit_points, anchors, controlled)
        yield W, W @ force


REPEATS = 3


def timed(function, *arguments):
    """(result, fastest of REPEATS identical calls in us, first call in us). The calls are
    deterministic (same input, same warm start), so the minimum filters out preemption by
    other processes on a shared machine; the first call is the raw single-shot time."""
    fastest = raw = None
    for _ in range(REPEATS):
        start = time.perf_counter_ns()
        result = function(*arguments)
        elapsed = (time.perf_counter_ns() - start) * 1e-3
        raw = elapsed if raw is None else raw
        fastest = elapsed if fastest is None else min(fastest, elapsed)
    return result, fastest, raw


def summary(samples, raw_samples) -> dict:
    values, raw = np.asarray(samples), np.asarray(raw_samples)
    return {"median_us": round(float(np.median(values)), 2),
            "p99_us": round(float(np.percentile(values, 99)), 2),
            "max_us": round(float(values.max()), 2),
            "raw_median_us": round(float(np.median(raw)), 2),
            "raw_p99_us": round(float(np.percentile(raw, 99)), 2), "calls": int(values.size)}


def run_case(rng, cable_count, dof_count, configurations, steps):
    allocator = ForceAllocator(F_MIN, F_MAX, F_PREF, ALPHA, C1, C2)
    slacked = ForceAllocator(F_MIN, F_MAX, F_PREF, ALPHA, C1, C2, slack_weights=1.0)
    slsqp = SlsqpAllocator(allocator)
    keys = ("ours_warm", "ours_cold", "slsqp_warm", "slsqp_cold", "qp_osqp", "ours_slacked_warm")
    times = {key: [] for key in keys}
    raw_times = {key: [] for key in keys}

    def record(key, fastest, raw):
        times[key].append(fastest)
        raw_times[key].append(raw)

    iterations = {"warm": [], "cold": []}
    worst_difference = 0.0
    failures = 0
    for _ in range(configurations):
        qp = QuadraticProgramAllocator(F_MIN, F_MAX, F_PREF)
        previous = previous_slacked = None
        previous_slsqp = None
        for step, (W, w_ref) in enumerate(trajectory(rng, cable_count, dof_count, steps)):
            warm, *elapsed = timed(allocator.solve, W, w_ref, previous)
            if previous is not None:                       # the first sample has no warm start
                record("ours_warm", *elapsed)
                iterations["warm"].append(warm.iterations)
            cold, *elapsed = timed(allocator.solve, W, w_ref)
            record("ours_cold", *elapsed)
            iterations["cold"].append(cold.iterations)
            failures += (not warm.converged) + (not cold.converged)
            reference, *elapsed = timed(slsqp.solve, W, w_ref, previous_slsqp)
            if previous_slsqp is not None:
                record("slsqp_warm", *elapsed)
            if step % COLD_SLSQP_EVERY == 0:
                _, *elapsed = timed(slsqp.solve, W, w_ref)
                record("slsqp_cold", *elapsed)
            # OSQP warm-starts from its own last call: repeating the call would flatter it.
            start = time.perf_counter_ns()
            qp.solve(W, w_ref)
            elapsed_qp = (time.perf_counter_ns() - start) * 1e-3
            record("qp_osqp", elapsed_qp, elapsed_qp)
            slack_solution, *elapsed = timed(slacked.solve, W, w_ref, previous_slacked)
            if previous_slacked is not None:
                record("ours_slacked_warm", *elapsed)
            worst_difference = max(worst_difference,
                                   float(np.max(np.abs(reference.forces - warm.forces))))
            previous, previous_slacked, previous_slsqp = warm, slack_solution, reference.forces
    result = {key: summary(times[key], raw_times[key]) for key in keys}
    result["iterations"] = {key: {"mean": round(float(np.mean(values)), 2),
                                  "max": int(np.max(values))}
                            for key, values in iterations.items()}
    result["not_converged"] = failures
    result["max_force_difference_to_slsqp_N"] = round(worst_difference, 6)
    ours = result["ours_warm"]["median_us"]
    result["speedup_median"] = {
        "slsqp_warm_over_ours_warm": round(result["slsqp_warm"]["median_us"] / ours, 1),
        "slsqp_cold_over_ours_warm": round(result["slsqp_cold"]["median_us"] / ours, 1),
        "slsqp_cold_over_ours_cold": round(result["slsqp_cold"]["median_us"]
                                           / result["ours_cold"]["median_us"], 1),
        "qp_osqp_over_ours_warm": round(result["qp_osqp"]["median_us"] / ours, 1),
    }
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer configurations and samples")
    parser.add_argument("--seed", type=int, default=2021)
    arguments = parser.parse_args()
    configurations, steps = (2, 150) if arguments.quick else (6, 500)
    rng = np.random.default_rng(arguments.seed)
    started = time.perf_counter()
    cases = {}
    gc.disable()      # no collector pauses inside the timed calls (collected between cases)
    try:
        for cable_count, dof_count in ((4, 3), (8, 6)):
            cases[f"n{cable_count}_m{dof_count}"] = run_case(rng, cable_count, dof_count,
                                                             configurations, steps)
            gc.collect()
    finally:
        gc.enable()
    for name, result in cases.items():
        ours_warm, ours_cold = result["ours_warm"], result["ours_cold"]
        print(f"{name}: ours warm median {ours_warm['median_us']} us, "
              f"p99 {ours_warm['p99_us']} us "
              f"(raw p99 {ours_warm['raw_p99_us']} us, "
              f"iterations mean {result['iterations']['warm']['mean']}); "
              f"cold median {ours_cold['median_us']} us, p99 {ours_cold['p99_us']} us")
        print(f"{name}: SLSQP warm {result['slsqp_warm']['median_us']} us, "
              f"cold {result['slsqp_cold']['median_us']} us; "
              f"OSQP QP {result['qp_osqp']['median_us']} us; "
              f"slacked warm {result['ours_slacked_warm']['median_us']} us")
        print(f"{name}: speed-up (median) {result['speedup_median']}; "
              f"not converged {result['not_converged']}; "
              f"max |f - f_SLSQP| {result['max_force_difference_to_slsqp_N']} N")
    report = {
        "benchmark": "force_allocation",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "sample_time_s": SAMPLE_TIME,
        "timing": f"fastest of {REPEATS} identical calls per sample (raw_*: first call)",
        "configurations_per_case": configurations,
        "samples_per_configuration": steps,
        "cost": {"f_min": F_MIN, "f_max": F_MAX, "f_pref": F_PREF,
                 "alpha": ALPHA, "c1": C1, "c2": C2},
        "cases": cases,
        "wall_time_s": round(time.perf_counter() - started, 1),
    }
    print(json.dumps(report, separators=(",", ":")))


if __name__ == "__main__":
    main()
