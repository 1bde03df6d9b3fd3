"""What the network between the lab's computers did to a run, from its bag (ROS-free).

Three figures of issue 15 that every run's report gets (reathm_bringup.report adds them to
``summary.json``), and one of a cut link:

- :func:`hop_latency`: the chain pose -> w_I -> w_ref -> f_c -> theta_c hop by hop, as each
  receiving node timed its input (reathm_common.hop_timing: the input's age at the callback's
  start, now minus the pose acquisition stamp, on the receiver's clock; their last
  /diagnostics values, medians and p99 over the last 4000 messages) and the drives (basin_sim:
  theta_c's age at reception). The increment from one input to the next is that hop: the
  previous node's work plus the transport to the next, a network link where the two run on
  different computers. Across computers the ages are differences of two computers' clocks:
  they are as good as the clock synchronisation (the README's lab section: chrony or PTP).
- :func:`messages_lost`: per topic of the 200 Hz loop, the samples the recorder should have
  had between the release and the experiment's end (one per sample instant of the
  simulator's grid; the chain topics carry the stamp of the pose sample behind them) against
  the distinct stamps it has. A sample missing at the recorder was lost on its way there or
  never made because an input upstream was lost (a pose lost before the numerical computer
  makes no w_I); the relay's own counters (reathm_bringup.link_relay) say per link what the
  network dropped.
- :func:`load_reference_horizon`: the delay compensation's horizon (the load_reference node's
  ``horizon_s``, set from the stamps when ``horizon_from_stamps`` is on) and the delay it
  measured, over the run after the release.
- :func:`cut_episode`: a link cut for a window: when each winch controller went to safe
  pretension after the cut began (against its stale timeout), when it came back after the
  link returned, the cable forces against [f_min, f_max] over the episode, and whether the
  bag holds the episode without a gap.
"""
from __future__ import annotations

import math
import re
from typing import Any

import numpy as np

from reathm_bringup.bagdata import RunRecord, last_values

__all__ = ["HOPS", "LOOP_TOPICS", "hop_latency", "messages_lost", "load_reference_horizon",
           "cut_episode"]

#: The hops of the chain: (name, the receiving node's diagnostics name prefix, what it
#: receives). The drives' reception of theta_c is the last one (basin_sim's values).
HOPS = (("pose -> numerical_substructure", "numerical_substructure:", "pose"),
        ("w_I -> load_reference", "load_reference:", "w_I"),
        ("w_ref -> force_allocation", "force_allocation:", "w_ref"),
        ("f_c -> winch_controller", "winch_controller", "f_c"))

#: The loop's 200 Hz topics whose samples are counted (winch topics are added per winch).
LOOP_TOPICS = ("/reathm/platform/pose", "/reathm/load/numerical", "/reathm/load/reference",
               "/reathm/cables/target", "/reathm/sim/pose", "/reathm/sim/ideal_pose",
               "/reathm/sim/cable_forces")


#: Topics stamped with the simulator's sample instant (the rest of LOOP_TOPICS and the winch
#: commands carry the pose acquisition time; the winch states their sample instant).
_SAMPLE_STAMPED = ("/reathm/sim/pose", "/reathm/sim/ideal_pose", "/reathm/sim/cable_forces")


def hop_latency(record: RunRecord) -> dict[str, Any]:
    """Per hop the input's age at the receiving node (median, p99, ms; mean over the nodes
    of a kind, e.g. the winch controllers) and the increment over the previous hop's input
    (module docstring); ``at_drive``: theta_c's age at the drives; ``mocap_delay_ms``: the
    simulated motion capture's delay, the first pose age's floor."""
    hops: list[dict[str, Any]] = []
    previous = None
    mocap = record.parameters.get("sim.mocap.delay")
    if mocap is not None:
        previous = float(mocap) * 1e3
    for name, prefix, message in HOPS:
        values = last_values(record, prefix, "hop_age_at_start_median_ms")
        if not values:
            continue
        median = float(np.mean([float(v["hop_age_at_start_median_ms"]) for v in values]))
        p99 = float(np.mean([float(v["hop_age_at_start_p99_ms"]) for v in values]))
        core = float(np.mean([float(v.get("hop_core_median_ms", "nan")) for v in values]))
        entry = {"hop": name, "message": message, "age_at_input_median_ms": median,
                 "age_at_input_p99_ms": p99, "receiver_core_median_ms": core,
                 "nodes": len(values)}
        if previous is not None:
            entry["increment_median_ms"] = median - previous
        hops.append(entry)
        previous = median
    result: dict[str, Any] = {"hops": hops}
    if mocap is not None:
        result["mocap_delay_ms"] = float(mocap) * 1e3
    drive = last_values(record, "basin_sim", "command_age_at_drive_median_ms")
    if drive:
        median = float(drive[-1]["command_age_at_drive_median_ms"])
        entry = {"hop": "theta_c -> drives (basin_sim)", "message": "theta_c",
                 "age_at_input_median_ms": median,
                 "age_at_input_p99_ms": float(drive[-1]["command_age_at_drive_p99_ms"]),
                 "nodes": 1}
        if previous is not None:
            entry["increment_median_ms"] = median - previous
        hops.append(entry)
    return result


def _experiment_window(record: RunRecord, released: float | None) -> tuple[float, float] | None:
    if released is None:
        return None
    duration = float(record.parameters.get("experiment.duration", math.nan))
    if not math.isfinite(duration):
        return None
    return released, released + duration


def messages_lost(record: RunRecord, released: float | None,
                  rate: float | None = None) -> dict[str, Any]:
    """Per loop topic (module docstring): ``expected`` samples between the release and the
    end of the experiment at ``rate`` (default ``sim.publish_rate``), ``received`` distinct
    stamps (winch commands: normal ones only, a safe-pretension command answers no pose),
    ``lost`` and ``rate_hz`` (received over the window)."""
    window = _experiment_window(record, released)
    if window is None:
        return {"error": "no release or no experiment.duration: no window to count in"}
    rate = float(rate or record.parameters.get("sim.publish_rate", 200.0))
    start, end = window
    period = 1.0 / rate
    # The chain's stamps are pose acquisition times: the samples the motion capture
    # delivered in the window were acquired its delay earlier.
    mocap = float(record.parameters.get("sim.mocap.delay", 0.0))
    expected = int(round((end - start) * rate))
    topics = list(LOOP_TOPICS) + sorted(
        topic for topic in record.topics
        if topic.startswith("/reathm/winch/") and topic.rsplit("/", 1)[1] in ("state",
                                                                             "command"))
    result: dict[str, Any] = {"window": [start, end], "rate_hz": rate, "expected": expected,
                              "topics": {}}
    for topic in topics:
        if topic not in record.topics:
            result["topics"][topic] = {"received": 0, "lost": expected, "lost_fraction": 1.0,
                                       "rate_hz": 0.0}
            continue
        series = record.series(topic)
        stamps = series.stamp
        if topic.endswith("/command"):
            stamps = stamps[~series.values["safe_mode"].astype(bool)]
        shift = 0.0 if topic in _SAMPLE_STAMPED or topic.endswith("/state") else mocap
        # Half a period inside each end: a sample at exactly the boundary counts once.
        lo = start - shift - 0.5 * period
        hi = lo + expected * period
        inside = stamps[(stamps >= lo) & (stamps < hi)]
        received = int(np.unique(np.round(inside / period)).size)
        lost = max(0, expected - received)
        result["topics"][topic] = {"received": received, "lost": lost,
                                   "lost_fraction": lost / expected if expected else 0.0,
                                   "rate_hz": received / (end - start)}
    return result


def load_reference_horizon(record: RunRecord, released: float | None) -> dict[str, Any] | None:
    """The delay compensation's horizon over the run (s): the load_reference node's
    ``horizon_s`` on /diagnostics after the release (median, last) and its measured delay
    (``measured_delay_s``), with whether it followed the stamps. None without the node."""
    times, horizons, delays = [], [], []
    for entry in record.diagnostics:
        if not entry.name.startswith("load_reference:") or "horizon_s" not in entry.values:
            continue
        if released is not None and entry.log_time < released:
            continue
        times.append(entry.log_time)
        horizons.append(float(entry.values["horizon_s"]))
        measured = entry.values.get("measured_delay_s", "None")
        delays.append(float(measured) if measured not in ("None", "") else math.nan)
    if not horizons:
        return None
    delays_array = np.asarray(delays)
    finite = delays_array[np.isfinite(delays_array)]
    return {"from_stamps": bool(record.parameters.get(
                "load_reference.horizon_from_stamps.enabled", False)),
            "configured_s": float(record.parameters.get("load_reference.horizon", math.nan)),
            "median_s": float(np.median(horizons)), "last_s": horizons[-1],
            "measured_delay_median_s": float(np.median(finite)) if finite.size else None,
            "reports": len(horizons)}


def _winch_names(record: RunRecord, kind: str) -> list[str]:
    pattern = re.compile(r"/reathm/winch/([^/]+)/" + kind)
    return sorted(match.group(1) for topic in record.topics
                  if (match := pattern.fullmatch(topic)))


def cut_episode(record: RunRecord, start: float, end: float, *, stale_timeout: float,
                safe_pretension: float, force_bounds: tuple[float, float],
                until: float | None = None, tolerance: float = 0.02,
                force_tolerance: float = 0.5, settle: float = 0.1,
                gap_limit: float = 0.1, hold: float = 2.0) -> dict[str, Any]:
    """A link cut over [start, end) (wall-clock s, the stamps' clock), judged on the
    commands stamped before ``until`` (the experiment's end: after it the simulator stops and
    every controller rightly goes safe). Per winch: the first safe-pretension command after
    ``start`` (``to_safe_s`` after it: due within ``stale_timeout`` + ``tolerance``), when
    its measured force first came within ``force_tolerance`` of ``safe_pretension``
    (``at_safe_pretension_s``: due within ``stale_timeout`` + ``settle``, the servo delay and
    the platform's motion) and its range while safe, the first normal command after that
    safe run (``recovered_s`` after ``end``) and whether it held: no safe command for
    ``hold`` s after it (``recovered``; a safe run later than that answers another cause, e.g.
    a stall of the machine, and is reported as ``later_safe_commands`` and
    ``later_safe_first_s`` after ``end``, not judged here); the measured and simulated
    forces from ``start`` - 1 s to the end against ``force_bounds``; the largest gap between
    recorded winch states over the episode (the bag holds it whole when it stays below
    ``gap_limit``) and the numerical computer's w_I resuming after the cut."""
    f_min, f_max = force_bounds
    until = math.inf if until is None else until
    winches: dict[str, Any] = {}
    for name in _winch_names(record, "command"):
        commands = record.series(f"/reathm/winch/{name}/command")
        judged = commands.stamp < until
        safe = commands.values["safe_mode"].astype(bool) & judged
        normal = ~commands.values["safe_mode"].astype(bool) & judged
        # A safe-pretension command carries the time it was computed (its stamp).
        safe_after = np.flatnonzero(safe & (commands.stamp >= start))
        entry: dict[str, Any] = {"safe_commands": int(safe_after.size),
                                 "within_stale_timeout": False, "recovered": False,
                                 "reached_safe_pretension": False}
        winches[name] = entry
        if not safe_after.size:
            continue
        first = safe_after[0]
        entry["to_safe_s"] = float(commands.stamp[first] - start)
        entry["within_stale_timeout"] = bool(entry["to_safe_s"] <= stale_timeout + tolerance)
        later = np.flatnonzero(normal[first:])
        back = first + later[0] if later.size else None
        if back is not None:
            entry["recovered_s"] = float(commands.log_time[back] - end)
            resumed = commands.stamp[back]
            after = np.arange(commands.stamp.size) >= back
            held = after & (commands.stamp < resumed + hold)
            entry["recovered"] = not bool(np.any(safe & held))
            later = np.flatnonzero(safe & after & ~held)
            entry["later_safe_commands"] = int(later.size)
            if later.size:
                entry["later_safe_first_s"] = float(commands.stamp[later[0]] - end)
        state_topic = f"/reathm/winch/{name}/state"
        if state_topic in record.topics:
            states = record.series(state_topic)
            safe_until = commands.stamp[back] if back is not None else until
            during = (states.stamp >= commands.stamp[first]) & (states.stamp < safe_until)
            force = states.values["force"][during]
            near = np.flatnonzero(np.abs(force - safe_pretension) <= force_tolerance)
            if near.size:
                entry["at_safe_pretension_s"] = float(states.stamp[during][near[0]] - start)
                entry["reached_safe_pretension"] = bool(
                    entry["at_safe_pretension_s"] <= stale_timeout + settle)
                held = force[near[0]:]
                entry["force_while_safe"] = [float(held.min()), float(held.max())]
    forces: dict[str, Any] = {}
    for label, topics in (("measured", [f"/reathm/winch/{n}/state"
                                        for n in _winch_names(record, "state")]),
                          ("simulated", ["/reathm/sim/cable_forces"])):
        values = []
        for topic in topics:
            if topic not in record.topics:
                continue
            series = record.series(topic)
            keep = (series.stamp >= start - 1.0) & (series.stamp < until)
            column = series.values["force" if label == "measured" else "forces"][keep]
            values.append(np.asarray(column, dtype=float).ravel())
        if values:
            joined = np.concatenate(values)
            forces[label] = {"min": float(joined.min()), "max": float(joined.max()),
                             "within_bounds": bool(f_min <= joined.min()
                                                   and joined.max() <= f_max)}
    gaps = []
    for name in _winch_names(record, "state"):
        times = record.series(f"/reathm/winch/{name}/state").log_time
        inside = times[(times >= start - 1.0) & (times <= end + 2.0)]
        if inside.size > 1:
            gaps.append(float(np.max(np.diff(inside))))
    numerical = record.topics.get("/reathm/load/numerical")
    resumed, during_cut = None, 0
    if numerical is not None:
        after = numerical.log_time[numerical.log_time >= end]
        resumed = float(after[0] - end) if after.size else None
        during_cut = int(np.count_nonzero((numerical.log_time >= start + 0.05)
                                          & (numerical.log_time < end)))
    recovered = [entry.get("recovered_s") for entry in winches.values()]
    return {"window": [start, end], "seconds": end - start, "stale_timeout_s": stale_timeout,
            "safe_pretension": safe_pretension, "winches": winches, "forces": forces,
            "largest_state_gap_s": max(gaps) if gaps else None,
            "bag_holds_episode": bool(gaps) and max(gaps) < gap_limit,
            "numerical_load_during_cut": during_cut,
            "numerical_load_resumed_s": resumed,
            "all_safe_within_timeout": bool(winches) and all(
                entry["within_stale_timeout"] and entry["reached_safe_pretension"]
                for entry in winches.values()),
            "all_recovered": bool(winches) and all(
                entry["recovered"] for entry in winches.values()),
            "recovered_s_max": max(r for r in recovered if r is not None)
            if any(r is not None for r in recovered) else None,
            "recovery_hold_s": hold,
            "later_safe_commands": sum(entry.get("later_safe_commands", 0)
                                       for entry in winches.values())}
