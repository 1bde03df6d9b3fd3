"""Benchmark: one cycle (observe + command) of the J-3 winch force controller core, per
controller, against the bare arithmetic of eq. (7) in the same run.

Drives each controller for ``--cycles`` 5 ms cycles along a 1 Hz drum-angle sine with a
sweeping target force, estimators in their configured modes (config/rigs/one_dof_rig.yaml),
and prints one JSON line: median and 99th percentile microseconds per cycle, and the share of
a 5 ms cycle that one winch's controller takes. Run from the repository root:

    .venv/bin/python bench/winch_controller.py [--cycles 20000]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from reathm_common.params import load_parameter_file
from reathm_winch_driver.config import CONTROLLER_NAMES, controller_config_from_params
from reathm_winch_driver.controllers import WinchForceController

ROOT = Path(__file__).resolve().parents[1]


def time_cycles(step, cycles: int) -> np.ndarray:
    durations = np.empty(cycles)
    clock = time.perf_counter
    for k in range(cycles):
        started = clock()
        step(k)
        durations[k] = clock() - started
    return durations[cycles // 10:] * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=20000)
    args = parser.parse_args()
    params = load_parameter_file(ROOT / "config/rigs/one_dof_rig.yaml")
    winch = params["rig.cable_names"][0]
    period = 0.005
    stiffness, offset = (params[f"rig.{winch}.spring_stiffness"],
                         params.get(f"rig.{winch}.spring_offset", 0.0))

    def signals(k):
        t = k * period
        drum = 0.5 * math.sin(2 * math.pi * t)
        target = 8.0 + 2.0 * math.sin(2 * math.pi * t / 7.0)
        return t, drum, drum + target / stiffness + offset, target

    def bare(k):  # eq. (7) alone: the floor of any controller
        t, drum, shaft, target = signals(k)
        return drum + target / stiffness + offset

    result = {"benchmark": "winch_controller", "cycles": args.cycles,
              "baseline_eq7_arithmetic": {}}
    floor = time_cycles(bare, args.cycles)
    result["baseline_eq7_arithmetic"] = {"median_us": float(np.median(floor)),
                                         "p99_us": float(np.percentile(floor, 99))}
    for name in CONTROLLER_NAMES:
        params["winch_controller.controller"] = name
        controller = WinchForceController(controller_config_from_params(params, winch))

        def cycle(k, controller=controller):
            t, drum, shaft, target = signals(k)
            controller.observe(t, drum, shaft, target)
            controller.command(t, target, t)

        durations = time_cycles(cycle, args.cycles)
        result[name] = {"median_us": float(np.median(durations)),
                        "p99_us": float(np.percentile(durations, 99)),
                        "share_of_5ms_cycle_median": float(np.median(durations)) / 5000.0,
                        "over_baseline_median": float(np.median(durations) / np.median(floor))}
        print(f"{name:17s} median {result[name]['median_us']:7.1f} us, "
              f"p99 {result[name]['p99_us']:7.1f} us "
              f"({100 * result[name]['share_of_5ms_cycle_median']:.2f} % of a 5 ms cycle)")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
