"""reathm-report: the report of a ReaTHM run, from its bag alone.

For a decay test: the decay analysis of C-2 eqs. 7-8 for the hybrid run (measured pose) and
for the ideal unpartitioned twin (/reathm/sim/ideal_pose), natural period and linear damping
of each and their relative differences; the end-to-end latency pose -> theta_c from the header
stamps (each stage's age when the recorder received it); the min/max of the commanded and the
simulated cable forces against the rig's [f_min, f_max]. When the run applied f_c through winch
controllers: the force tracking of every winch (J-3 eq. 6 MAE* per controller phase, and the
CANopen bridge's facts; reathm_bringup.tracking). When the run has the outer loop (w_ref,
f_c): the four sources of load actuation error of thesis Table 2.1 per controlled DOF, which
add up to the total load error w - w_I (reathm_bringup.load_errors: the definitions).
Writes ``summary.json`` and PNG plots.

Exit status 0, or 2 with one line on stderr when the bag cannot be read (not a rosbag2
folder, corrupt metadata or data) or ``--out`` cannot be written (checked before the bag is
read). The plots and ``summary.json`` are written to temporary files beside their targets and
renamed into place together once all are complete, so a failed write keeps the previous report.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from rosbags.highlevel import AnyReaderError
from rosbags.rosbag2 import ReaderError

from reathm_bringup.bagdata import RunRecord, Series, last_values, read_run, release_time
from reathm_bringup.decay import DecayAnalysisError, analyse_decay, relative_difference
from reathm_bringup.load_errors import (
    REFERENCE_TOPIC, SOURCE_NAMES, TARGET_TOPIC, LoadErrorSources, dof_unit, load_error_summary,
)
from reathm_bringup.network_figures import hop_latency, load_reference_horizon, messages_lost
from reathm_bringup.tracking import (
    analyse_tracking, tracking_headline, tracking_plot, tracking_winches,
)
from reathm_common.output import OutputPathError, StagedOutputs, check_output_directory
from reathm_common.params import ParameterError, get_float, get_float_array
from reathm_common.rig import rig_from_params
from reathm_numerical.config import substructure_factory_from_params
from reathm_numerical.mooring_linearisation import linearised_stiffness

__all__ = ["LATENCY_STAGES", "BagReadError", "summarise_run", "write_report", "main"]


class BagReadError(ValueError):
    """The bag cannot be read (missing, corrupt metadata or messages); the message names it."""

#: Stages of the chain whose age (recorder receive time - header stamp) is reported.
LATENCY_STAGES = {
    "pose": "/reathm/platform/pose",
    "numerical_load": "/reathm/load/numerical",
    "load_reference": "/reathm/load/reference",
    "cable_target": "/reathm/cables/target",
}
SIM_PHASE_DIAGNOSTIC = "basin_sim: basin simulator"


def _percentiles_ms(ages: np.ndarray) -> dict[str, float]:
    ages = ages[np.isfinite(ages)] * 1e3
    if ages.size == 0:
        return {"count": 0}
    return {"count": int(ages.size), "median_ms": float(np.median(ages)),
            "p99_ms": float(np.percentile(ages, 99)), "max_ms": float(np.max(ages))}


#: The planar coordinates a decay can be in: (pose field, name, unit, stiffness index of
#: ``numerical.mooring.stiffness``), in the order of ``sim.initial_pose``.
DECAY_COORDINATES = (("x", "surge", "m", 0), ("y", "sway", "m", 1), ("yaw", "yaw", "rad", 2))


def decay_coordinate(params: Mapping[str, Any]) -> tuple[str, str, str, int]:
    """The coordinate a decay test decays in: the one of ``sim.initial_pose`` (x, y, yaw) held
    furthest from the mooring's equilibrium (the origin), an entry of DECAY_COORDINATES."""
    offset = np.abs(get_float_array(params, "sim.initial_pose", length=3))
    return DECAY_COORDINATES[int(np.argmax(offset))]


#: The offset of the central difference that linearises a model's stiffness (m or rad, model
#: scale): small against the decays' 0.1-0.2 m, large against the static solve's tolerance.
LINEARISATION_OFFSET = 0.01


def mooring_stiffness(params: Mapping[str, Any], field: str, index: int) -> dict[str, Any]:
    """The numerical mooring's stiffness K in the decay's coordinate (C-2 eq. (8) needs it):
    the configured one of the linear model (C-2 eq. (1)), else the model's own linearised at
    the equilibrium, the origin of {a} (the central difference of its static load over
    +-LINEARISATION_OFFSET, reathm_numerical.mooring_linearisation; for MoorDyn its static
    solve at full scale, down-scaled). With the platform's mass and added mass in that
    coordinate, the undamped natural period 2 pi sqrt((m + a) / K) it predicts."""
    model = params.get("numerical.mooring.model", "linear")
    if model == "linear":
        stiffness = get_float_array(params, "numerical.mooring.stiffness", length=3)[index]
        result: dict[str, Any] = {"stiffness": stiffness, "source": "configured (C-2 eq. 1)"}
    else:
        factory = substructure_factory_from_params(params)
        stiffness = linearised_stiffness(factory, field, LINEARISATION_OFFSET)
        result = {"stiffness": stiffness,
                  "source": f"{model} linearised at the origin (+-{LINEARISATION_OFFSET:g})"}
    inertia_key = "sim.platform.yaw_inertia" if field == "yaw" else "sim.platform.mass"
    if inertia_key in params and "sim.platform.added_mass" in params and stiffness > 0.0:
        inertia = (get_float(params, inertia_key)
                   + get_float_array(params, "sim.platform.added_mass", length=3)[index])
        result["predicted_period"] = 2.0 * math.pi * math.sqrt(inertia / stiffness)
    return result


def twin_motion(record: RunRecord, released: float) -> dict[str, Any]:
    """The hybrid platform's measured motion against the ideal twin's after release, per
    planar coordinate, on the samples both have (the pose's acquisition stamps are the
    simulator's sample instants): RMS of the twin's motion about its mean, RMS of the hybrid
    minus the twin, and their ratio (a harmonic test's measure of fidelity; a decay's is its
    period and damping)."""
    hybrid, ideal = record.series("/reathm/platform/pose"), record.series("/reathm/sim/ideal_pose")
    hybrid_keys = np.round(hybrid.stamp * 1e6).astype(np.int64)
    ideal_keys = np.round(ideal.stamp * 1e6).astype(np.int64)
    _, hybrid_index, ideal_index = np.intersect1d(hybrid_keys, ideal_keys, return_indices=True)
    after = ideal.stamp[ideal_index] >= released
    hybrid_index, ideal_index = hybrid_index[after], ideal_index[after]
    result: dict[str, Any] = {"samples": int(hybrid_index.size)}
    if hybrid_index.size < 2:
        return result
    for field, name, unit, _ in DECAY_COORDINATES:
        twin_values = ideal.values[field][ideal_index]
        difference = hybrid.values[field][hybrid_index] - twin_values
        if name == "yaw":
            difference = np.angle(np.exp(1j * difference))
        twin_rms = float(np.sqrt(np.mean((twin_values - twin_values.mean()) ** 2)))
        difference_rms = float(np.sqrt(np.mean(difference ** 2)))
        result[name] = {"unit": unit, "twin_rms": twin_rms, "difference_rms": difference_rms,
                        "relative": difference_rms / twin_rms if twin_rms > 0.0 else None}
    return result


def _decay(series: Series, start: float, stiffness: float, field: str) -> dict[str, Any]:
    after = series.stamp >= start
    times = series.stamp[after] - start
    try:
        return analyse_decay(times, series.values[field][after], stiffness).as_dict()
    except DecayAnalysisError as error:
        return {"error": str(error)}


def _winch_topics(record: RunRecord, kind: str) -> list[str]:
    return sorted(topic for topic in record.topics
                  if topic.startswith("/reathm/winch/") and topic.endswith("/" + kind))


def _measured_forces(record: RunRecord, states: list[str], f_min: float) -> dict[str, Any]:
    """The load cells' range, each from the sample where its cable first reached f_min.

    A drive brought up on a slack cable (a rig powered up, the emulated CAN rack: f = 0)
    pulls it up to its safe pretension before the loop takes over; those first samples below
    f_min are the bring-up, reported as such (``bring_up``), not as a bound violated. Every
    sample after is judged, and a cable that never reached f_min is judged on all of them."""
    judged, bring_up = [], {}
    for topic in states:
        series = record.series(topic)
        force = series.values["force"]
        reached = np.flatnonzero(force >= f_min)
        start = int(reached[0]) if reached.size else 0
        if start:
            bring_up[topic] = {"samples": start, "min": float(force[:start].min()),
                               "seconds": float(series.stamp[start] - series.stamp[0])}
        judged.append(force[start:])
    measured = np.concatenate(judged)
    return {"min": float(measured.min()), "max": float(measured.max()), "bring_up": bring_up}


def controller_hop_ages(record: RunRecord) -> dict[str, float] | None:
    """The winch controllers' own timing of their f_c (reathm_common.hop_timing, their last
    /diagnostics values), averaged over the controllers, in ms: ``age_at_start`` (f_c's age
    when its cycle started) and ``computed`` (its age when theta_c was out). None when the run
    has no such values (an older bag, the in-process loop)."""
    last = last_values(record, "winch_controller", "hop_age_at_start_median_ms")
    if not last:
        return None
    starts = [float(values["hop_age_at_start_median_ms"]) for values in last]
    computed = [float(values["hop_age_at_start_median_ms"]) + float(values["hop_core_median_ms"])
                + float(values["hop_publish_median_ms"]) for values in last]
    return {"age_at_start": float(np.mean(starts)), "computed": float(np.mean(computed))}


def measured_loop_delays(latency: Mapping[str, Any], params: Mapping[str, Any],
                         controllers: Mapping[str, float] | None = None
                         ) -> dict[str, float] | None:
    """The in-process loop's two transport delays (reathm_sim.hybrid_loop) as a DDS run
    measured them on its stamps, medians in s: ``pipeline_delay`` = age of f_c at the winch
    controllers minus the simulator's mocap delay (pose delivery -> f_c at the controllers),
    ``command_delay`` = age of theta_c at the drive minus its age when the controller had it
    out. ``controllers`` (:func:`controller_hop_ages`) gives the controllers' side; without it
    the recorder stands for the controllers (its reception of f_c; it receives later than they
    do, so this overstates the pipeline and understates the command delay). None without a
    simulated mocap delay or without the stages."""
    target = latency.get("cable_target", {})
    drive = latency.get("shaft_angle_command_at_drive", {})
    if "sim.mocap.delay" not in params or not drive.get("count"):
        return None
    if controllers is not None:
        at_controllers, computed = controllers["age_at_start"], controllers["computed"]
    elif target.get("count"):
        at_controllers = computed = target["median_ms"]
    else:
        return None
    mocap_delay = get_float(params, "sim.mocap.delay")
    return {"pipeline_delay": max(0.0, at_controllers * 1e-3 - mocap_delay),
            "command_delay": max(0.0, (drive["median_ms"] - computed) * 1e-3)}


def summarise_run(record: RunRecord) -> dict[str, Any]:
    """Every figure of the report, as a JSON-ready dict."""
    return _summarise(record)[0]


def _summarise(record: RunRecord) -> tuple[dict[str, Any], LoadErrorSources | None]:
    """The summary and the load error sources behind its ``load_error_sources`` (None when
    the run has no outer loop or cannot give them), for the plots."""
    params = record.parameters
    summary: dict[str, Any] = {"transport": record.transport,
                               "message_counts": record.message_counts}
    if record.transport == "in-process":  # no DDS ran: the loop assumed these transport delays
        summary["in_process_delays"] = {
            key: params[f"in_process.{key}"] for key in ("pipeline_delay", "command_delay")
            if f"in_process.{key}" in params}
    rig = rig_from_params(params)
    f_min, f_max = float(np.min(rig.force_min)), float(np.max(rig.force_max))
    summary["rig"] = {"name": rig.name, "cables": list(rig.cable_names),
                      "force_min": f_min, "force_max": f_max}

    # Decay: hybrid (measured pose) against the ideal twin, C-2 eqs. 7-8.
    released = release_time(record)
    summary["release_time"] = released
    twin = released is not None and "/reathm/sim/ideal_pose" in record.topics
    if twin:
        summary["twin_motion"] = twin_motion(record, released)
    offset = "sim.initial_pose" in params and bool(np.any(get_float_array(
        params, "sim.initial_pose", length=3)))
    if twin and offset:         # a decay test: released from an offset
        field, name, _, index = decay_coordinate(params)
        mooring = mooring_stiffness(params, field, index)
        stiffness = mooring["stiffness"]
        hybrid = _decay(record.series("/reathm/platform/pose"), released, stiffness, field)
        ideal = _decay(record.series("/reathm/sim/ideal_pose"), released, stiffness, field)
        decay: dict[str, Any] = {"coordinate": name, "stiffness": stiffness,
                                 "stiffness_source": mooring["source"], "hybrid": hybrid,
                                 "ideal": ideal}
        if "predicted_period" in mooring:
            decay["predicted_period"] = mooring["predicted_period"]
        if "error" not in hybrid and "error" not in ideal:
            decay["period_relative_difference"] = relative_difference(hybrid["period"],
                                                                      ideal["period"])
            decay["damping_relative_difference"] = relative_difference(hybrid["damping"],
                                                                       ideal["damping"])
        summary["decay"] = decay

    # Latency from the stamps: the age of each stage when recorded; theta_c is the end.
    latency = {stage: _percentiles_ms(record.series(topic).age)
               for stage, topic in LATENCY_STAGES.items() if topic in record.topics}
    commands = _winch_topics(record, "command")
    if commands:  # normal commands only: a safe-pretension command answers no pose
        latency["shaft_angle_command"] = _percentiles_ms(np.concatenate(
            [record.series(topic).age[~record.series(topic).values["safe_mode"].astype(bool)]
             for topic in commands]))
    at_drive = [d.values for d in record.diagnostics
                if "command_age_at_drive_median_ms" in d.values]
    if at_drive:  # measured by the simulated drives on reception (basin_sim diagnostics)
        latency["shaft_angle_command_at_drive"] = {
            "median_ms": float(at_drive[-1]["command_age_at_drive_median_ms"]),
            "p99_ms": float(at_drive[-1]["command_age_at_drive_p99_ms"]),
            "count": int(at_drive[-1]["command_age_samples"])}
    summary["latency"] = latency
    # Hop by hop as the receiving nodes timed their inputs, the samples missing at the
    # recorder per topic, the delay compensation's horizon (reathm_bringup.network_figures).
    summary["hop_latency"] = hop_latency(record)
    summary["messages_lost"] = messages_lost(record, released)
    horizon = load_reference_horizon(record, released)
    if horizon is not None:
        summary["load_reference_horizon"] = horizon
    measured = measured_loop_delays(latency, params, controller_hop_ages(record))
    if record.transport != "in-process" and measured is not None:
        summary["measured_loop_delays"] = measured

    # Forces against the rig's bounds.
    forces: dict[str, Any] = {}
    if "/reathm/cables/target" in record.topics:
        commanded = record.series("/reathm/cables/target").values["forces"]
        forces["commanded"] = {"min": float(commanded.min()), "max": float(commanded.max())}
    if "/reathm/sim/cable_forces" in record.topics:
        simulated = record.series("/reathm/sim/cable_forces").values["forces"]
        if released is not None:
            simulated = simulated[record.series("/reathm/sim/cable_forces").stamp >= released]
        forces["simulated"] = {"min": float(simulated.min()), "max": float(simulated.max())}
    states = _winch_topics(record, "state")
    if states:
        forces["measured"] = _measured_forces(record, states, f_min)
    for entry in forces.values():
        entry["within_bounds"] = bool(f_min <= entry["min"] and entry["max"] <= f_max)
    summary["forces"] = forces

    if "/reathm/allocation/status" in record.topics:
        status = record.series("/reathm/allocation/status").values
        summary["allocation"] = {
            "solves": int(status["iterations"].size),
            "solve_time_median_ms": float(np.median(status["solve_time"]) * 1e3),
            "solve_time_p99_ms": float(np.percentile(status["solve_time"], 99) * 1e3),
            "iterations_median": float(np.median(status["iterations"])),
            "not_converged": int(np.sum(~status["converged"].astype(bool))),
            "slack_active": int(np.sum(status["slack_active"].astype(bool))),
            "fallbacks": int(np.sum(status["fallback"].astype(bool)))}
    if released is not None:  # safe-pretension commands while the experiment ran
        end = released + float(params.get("experiment.duration", np.inf))
        summary["safe_mode_commands_during_run"] = {
            topic: int(np.count_nonzero(
                record.series(topic).values["safe_mode"]
                & (record.series(topic).stamp >= released) & (record.series(topic).stamp <= end)))
            for topic in commands}
    # Force tracking per winch (J-3 eq. 6) and the CAN bridge's facts, when f_c was applied.
    if tracking_winches(record) and "/reathm/cables/target" in record.topics:
        summary["tracking"] = analyse_tracking(record)
    # The four sources of load actuation error (thesis Table 2.1), when the outer loop ran.
    sources = None
    if REFERENCE_TOPIC in record.topics and TARGET_TOPIC in record.topics:
        summary["load_error_sources"], sources = load_error_summary(record)
    summary["diagnostics_errors"] = sorted({f"{d.name}: {d.message}" for d in record.diagnostics
                                            if d.level >= 2})
    return summary, sources


#: How the load error plot draws each series: (name, label, style, z-order). The load-cell
#: noise in (3) and (4) is drawn below the smoother (1), (2) and the total.
_LOAD_ERROR_LINES = (("delay_induced", "(1) delay-induced w_ref - w_I", "-", 3),
                     ("force_allocation", "(2) allocation W f_c - w_ref", "-", 4),
                     ("force_estimation", "(3) estimation W (f - f_hat)", "-", 1),
                     ("target_force_tracking", "(4) tracking W (f_hat - f_c)", "-", 2),
                     ("total", "total w - w_I", "k-", 5))


def _load_error_plot(sources: LoadErrorSources, summary: dict[str, Any], out: Path,
                     outputs: StagedOutputs, plt) -> str:
    """load_errors.png: per controlled DOF the four sources of Table 2.1 and the total."""
    section = summary["load_error_sources"]
    origin = section["samples"]["release_time"]
    origin = float(sources.times[0]) if origin is None else origin
    time = sources.times - origin
    stride = max(1, time.size // 20000)
    series = {**sources.sources(), "total": sources.total}
    figure, axes = plt.subplots(len(sources.dof_names), 1, sharex=True, squeeze=False,
                                figsize=(10, 2.8 * len(sources.dof_names)))
    for column, (dof, axis) in enumerate(zip(sources.dof_names, axes[:, 0])):
        for name, label, style, zorder in _LOAD_ERROR_LINES:
            rms = section["rms"][name][dof]
            axis.plot(time[::stride], series[name][::stride, column], style, zorder=zorder,
                      lw=1.2 if name == "total" else 0.7, label=f"{label}, RMS {rms:.4f}")
        axis.set(ylabel=f"{dof} [{dof_unit(dof)}]")
        axis.grid(True)
        axis.legend(fontsize=7, ncol=2, loc="upper right")
    axes[0, 0].set_title("Load actuation errors (thesis Table 2.1), W at the true pose")
    axes[-1, 0].set_xlabel("time since release [s]")
    figure.tight_layout()
    figure.savefig(outputs.stage(out / "load_errors.png"), dpi=110)
    plt.close(figure)
    return "load_errors.png"


def _plots(record: RunRecord, summary: dict[str, Any], out: Path,
           outputs: StagedOutputs, load_errors: LoadErrorSources | None = None) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    released = summary.get("release_time") or 0.0
    if "decay" in summary:
        field, name, unit, _ = decay_coordinate(record.parameters)
        figure, axis = plt.subplots(figsize=(10, 4))
        for topic, label, style in (("/reathm/platform/pose", "hybrid (measured pose)", "-"),
                                    ("/reathm/sim/ideal_pose", "ideal twin", "--")):
            series = record.series(topic)
            keep = series.stamp >= released
            axis.plot(series.stamp[keep] - released, series.values[field][keep], style,
                      label=label)
        for key, marker in (("hybrid", "o"), ("ideal", "x")):
            result = summary["decay"][key]
            if "extremum_times" in result:
                axis.plot(result["extremum_times"], result["extremum_values"], marker, ms=4,
                          label=f"{key} extrema, T = {result['period']:.3f} s")
        axis.set(xlabel="time since release [s]", ylabel=f"{name} {field} [{unit}]",
                 title=f"{name.capitalize()} decay (C-2 eqs. 7-8)")
        axis.grid(True)
        axis.legend()
        figure.tight_layout()
        figure.savefig(outputs.stage(out / "decay.png"), dpi=110)
        plt.close(figure)
        written.append("decay.png")
    if "/reathm/cables/target" in record.topics:
        figure, axis = plt.subplots(figsize=(10, 4))
        target = record.series("/reathm/cables/target")
        names = summary["rig"]["cables"]
        # f_c may name only some cables (a force profile on the 1-DOF rig's actuator 1).
        for index, name in enumerate(target.values["cable_names"][0]):
            axis.plot(target.stamp - released, target.values["forces"][:, index],
                      label=f"f_c {name}")
        if "/reathm/sim/cable_forces" in record.topics:
            simulated = record.series("/reathm/sim/cable_forces")
            for index, name in enumerate(names):
                axis.plot(simulated.stamp - released, simulated.values["forces"][:, index], ":",
                          label=f"f {name} (simulated)")
        for bound in (summary["rig"]["force_min"], summary["rig"]["force_max"]):
            axis.axhline(bound, color="k", lw=0.8)
        axis.set(xlabel="time since release [s]", ylabel="cable force [N]", title="Cable forces")
        axis.grid(True)
        axis.legend(ncol=4, fontsize=7)
        figure.tight_layout()
        figure.savefig(outputs.stage(out / "cable_forces.png"), dpi=110)
        plt.close(figure)
        written.append("cable_forces.png")
    commands = _winch_topics(record, "command")
    if commands:
        figure, axis = plt.subplots(figsize=(7, 4))
        for stage, topic in list(LATENCY_STAGES.items()) + [("shaft_angle_command", commands[0])]:
            if topic in record.topics:
                ages = record.series(topic).age * 1e3
                axis.hist(ages[np.isfinite(ages)], bins=80, histtype="step", label=stage)
        axis.set(xlabel="age since pose acquisition [ms]", ylabel="messages", yscale="log",
                 title="Latency along the chain (from header stamps)")
        axis.legend()
        figure.tight_layout()
        figure.savefig(outputs.stage(out / "latency.png"), dpi=110)
        plt.close(figure)
        written.append("latency.png")
    if "tracking" in summary:
        written += tracking_plot(record, summary["tracking"], out, outputs)
    if load_errors is not None and load_errors.times.size:
        written.append(_load_error_plot(load_errors, summary, out, outputs, plt))
    return written


def _read_bag(bag: Path) -> RunRecord:
    if not (Path(bag) / "metadata.yaml").is_file():
        raise BagReadError(f"{bag} is not a rosbag2 folder (no metadata.yaml)")
    try:
        return read_run(bag)
    except (AnyReaderError, ReaderError, yaml.YAMLError, KeyError, TypeError, ValueError,
            OSError) as error:
        detail = " ".join(str(error).split()) or type(error).__name__
        raise BagReadError(f"cannot read the bag {bag}: {detail}") from None


def write_report(bag: Path, out: Path) -> dict[str, Any]:
    """Read the bag, write summary.json and the plots into ``out``; return the summary.

    Raises OutputPathError (``out`` unusable, before reading), BagReadError, ParameterError or
    KeyError (the run's parameters or topics), OSError (a failed write: the previous files of
    ``out`` stay as they were)."""
    out = check_output_directory(out)
    record = _read_bag(Path(bag))
    summary, load_errors = _summarise(record)
    out.mkdir(parents=True, exist_ok=True)
    with StagedOutputs() as outputs:
        summary["plots"] = _plots(record, summary, out, outputs, load_errors)
        outputs.write_text(out / "summary.json", json.dumps(summary, indent=2, sort_keys=True))
    return summary


def missed_timing(summary: Mapping[str, Any],
                  at_drive_p99_budget_ms: float | None = None) -> str | None:
    """Why a DDS run missed its timing, or None when it kept it: winch states below 98 % of
    the simulator's rate (it fell behind real time: a machine too loaded for the graph),
    safe-pretension commands during the run (the winch controllers rightly held safe
    pretension), or, given a budget, pose acquisition -> theta_c at the drive p99 beyond it.
    A figure of the loop's fidelity only means something for a run that kept its timing."""
    problems = []
    drive = summary.get("latency", {}).get("shaft_angle_command_at_drive")
    if at_drive_p99_budget_ms is not None and drive is not None \
            and drive["p99_ms"] > at_drive_p99_budget_ms:
        problems.append(f"pose -> theta_c at the drive p99 {drive['p99_ms']:.1f} ms > "
                        f"{at_drive_p99_budget_ms} ms (median {drive['median_ms']:.1f} ms)")
    for winch, entry in summary.get("tracking", {}).get("winches", {}).items():
        nominal = 1.0 / entry["sample_period"]   # the states' median spacing: the sim's grid
        if entry["state_rate"] < 0.98 * nominal:  # samples lost: the sim fell behind real time
            problems.append(f"{winch}: winch states at {entry['state_rate']:.1f} Hz of "
                            f"{nominal:.0f} Hz")
    safe = {topic: count for topic, count in
            summary.get("safe_mode_commands_during_run", {}).items() if count}
    if safe:
        problems.append(f"safe-pretension commands during the run: {safe}")
    return "; ".join(problems) or None


def headline(summary: dict[str, Any]) -> list[str]:
    """The few lines a person reads first, with the issue's acceptance checks."""
    lines = []
    if summary.get("transport") == "in-process":
        delays = summary.get("in_process_delays", {})
        lines.append("transport: in-process (no DDS graph ran; assumed transport delays: "
                     + ", ".join(f"{key} {value * 1e3:.2f} ms" for key, value in delays.items())
                     + ")")
    else:
        line = "transport: dds (the node graph)"
        measured = summary.get("measured_loop_delays")
        if measured:
            line += ("; loop delays measured on the stamps (medians, the in_process keys that "
                     "reproduce them): " + ", ".join(f"{key} {value * 1e3:.2f} ms"
                                                    for key, value in measured.items()))
        lines.append(line)
    decay = summary.get("decay", {})
    motion = summary.get("twin_motion", {})
    if not decay and motion.get("samples", 0) > 1:    # no decay: how far from the twin
        entries = [(name, motion[name]) for name in ("surge", "sway", "yaw")
                   if motion.get(name, {}).get("relative") is not None]
        if entries:
            name, entry = max(entries, key=lambda item: item[1]["twin_rms"])
            lines.append(f"motion against the ideal twin, {name}: RMS {entry['twin_rms']:.4g} "
                         f"{entry['unit']}, hybrid - twin RMS {entry['difference_rms']:.3g} "
                         f"{entry['unit']} ({entry['relative'] * 100:.1f} %)")
    if "period_relative_difference" in decay:
        difference = decay["period_relative_difference"]
        lines.append(f"natural period: hybrid {decay['hybrid']['period']:.3f} s, ideal twin "
                     f"{decay['ideal']['period']:.3f} s, difference {difference * 100:+.2f} % "
                     f"[{'ok' if abs(difference) <= 0.03 else 'OUTSIDE'} 3 %]")
        lines.append(f"linear damping: hybrid {decay['hybrid']['damping']:.2f} N s/m, ideal twin "
                     f"{decay['ideal']['damping']:.2f} N s/m, difference "
                     f"{decay['damping_relative_difference'] * 100:+.1f} %")
        if "predicted_period" in decay:
            lines.append(f"mooring stiffness {decay['stiffness']:.3g} "
                         f"({decay['stiffness_source']}): natural period "
                         f"{decay['predicted_period']:.3f} s predicted")
    elif decay:
        lines.append(f"decay analysis failed: hybrid {decay['hybrid'].get('error', 'ok')}, "
                     f"ideal {decay['ideal'].get('error', 'ok')}")
    end = summary.get("latency", {}).get("shaft_angle_command")
    if end and end.get("count"):
        # The chain starts at the pose sample (outer loop), else at the winch state sample
        # that clocked f_c (a force profile on the 1-DOF rig).
        source = "pose" if "pose" in summary.get("latency", {}) else "winch state"
        lines.append(f"latency {source} -> theta_c (recorded): median {end['median_ms']:.2f} ms, "
                     f"p99 {end['p99_ms']:.2f} ms ({end['count']} commands)")
    drive = summary.get("latency", {}).get("shaft_angle_command_at_drive")
    if drive:
        lines.append(f"latency pose -> theta_c (at the drive): "
                     f"median {drive['median_ms']:.2f} ms, "
                     f"p99 {drive['p99_ms']:.2f} ms")
    rig = summary["rig"]
    for kind, entry in summary.get("forces", {}).items():
        line = (f"{kind} cable forces: {entry['min']:.2f} .. {entry['max']:.2f} N within "
                f"[{rig['force_min']:g}, {rig['force_max']:g}]: "
                f"{'ok' if entry['within_bounds'] else 'VIOLATED'}")
        if entry.get("bring_up"):
            slack = entry["bring_up"].values()
            line += (f" (from the end of bring-up: the drives pulled {len(slack)} cable(s) from "
                     f"{min(b['min'] for b in slack):.2f} N to f_min in at most "
                     f"{max(b['seconds'] for b in slack):.2f} s)")
        lines.append(line)
    if "tracking" in summary:
        lines += tracking_headline(summary["tracking"])
    sources = summary.get("load_error_sources")
    if sources:
        lines.append(_load_error_headline(sources))
    return lines


def _load_error_headline(sources: Mapping[str, Any]) -> str:
    """One line: the RMS of each source of Table 2.1 in the dominant DOF, and the identity."""
    if "error" in sources:
        return f"load errors (thesis Table 2.1): not available: {sources['error']}"
    if "dominant_dof" not in sources:
        return "load errors (thesis Table 2.1): no sample to evaluate them at"
    dof = sources["dominant_dof"]
    rms = {name: sources["rms"][name][dof] for name in (*SOURCE_NAMES, "total")}
    return (f"load errors (thesis Table 2.1), RMS in {dof} [{sources['units'][dof]}]: "
            f"delay-induced {rms['delay_induced']:.4f}, allocation "
            f"{rms['force_allocation']:.4f}, estimation {rms['force_estimation']:.4f}, "
            f"tracking {rms['target_force_tracking']:.4f}; total w - w_I {rms['total']:.4f} "
            f"(sources - total <= {sources['identity_residual']:.1e}, "
            f"{sources['samples']['used']} samples)")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="reathm-report", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="a bag written by reathm-record")
    parser.add_argument("--out", type=Path, required=True,
                        help="folder for summary.json and plots")
    args = parser.parse_args(argv)
    if not (args.bag / "metadata.yaml").is_file():
        print(f"reathm-report: {args.bag} is not a rosbag2 folder (no metadata.yaml)",
              file=sys.stderr)
        return 2
    try:
        summary = write_report(args.bag, args.out)
    except (ParameterError, OutputPathError, BagReadError) as error:
        print(f"reathm-report: {error}", file=sys.stderr)
        return 2
    except KeyError as error:
        print(f"reathm-report: the run in {args.bag} lacks {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"reathm-report: cannot write into {args.out}: {error.strerror or error}",
              file=sys.stderr)
        return 2
    for line in headline(summary):
        print(line)
    print(f"report written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
