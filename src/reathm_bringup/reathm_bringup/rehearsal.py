"""The rig rehearsal's figures (issue 12, "Must show"), beside ``make demo``'s, in one report.

``make demo-rig`` runs ``make demo``'s graph (basin_sim: the simulated mocap and drives) and
the rehearsal graph (config/graphs/barge_rig_rehearsal.yaml: qtm_client and canopen_bridge on
the rig emulator's QTM RT server and CiA 402 drives) into ``<out>/simulator`` and ``<out>/rig``
(reathm-demo each), then ``python -m reathm_bringup.rehearsal <out>`` reads their two
summary.json and the rehearsal's bag and writes ``<out>/rehearsal.json``, printing:

* the natural period, hybrid against the ideal twin (C-2 eqs. 7-8), of both runs, and whether
  the rehearsal's is within 3 % of its twin's;
* the pose frames: the QTM client's frame rate and its drop count (its diagnostics in the bag)
  and the frames the emulated QTM sent;
* faults: the errors on /diagnostics up to the emulator's end of experiment (its "experiment
  finished"), and safe-pretension commands while the experiment ran; the errors after it are
  listed apart (``errors_after_run``), not faults of the run: the emulator exits first, as
  basin_sim ends a run, and the bridge's socketcand link then breaks (BrokenPipeError) before
  the launcher stops it. A broken pipe during the run stays a fault;
* the end-to-end latency at the drive: ``make demo``'s pose acquisition -> theta_c reaching the
  simulated drive (basin_sim) beside the rehearsal's QTM frame time -> the RPDO that carries
  theta_c latched by the emulated drive (rig_emulator), median and p99.
"""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from reathm_bringup.bagdata import read_run

__all__ = ["rehearsal_figures", "main"]


def _last_value(record, name_prefix: str, key: str) -> str | None:
    for entry in reversed(record.diagnostics):
        if entry.name.startswith(name_prefix) and key in entry.values:
            return entry.values[key]
    return None


def _frame_rates(record) -> list[float]:
    return [float(entry.values["frame_rate_hz"]) for entry in record.diagnostics
            if entry.name.startswith("qtm_client") and "frame_rate_hz" in entry.values]


def _run_end(record, summary: Mapping[str, Any]) -> tuple[float | None, str]:
    """(end, where it is from): the log time of the rig emulator's end of experiment
    ("emulator"); without it in the bag, the end of the experiment's window in the report,
    release + experiment.duration ("window", said in the report: an emulator that never ended
    its experiment would hide the errors after it); (None, "none") when the experiment was
    never released."""
    for entry in record.diagnostics:
        if entry.name.startswith("rig_emulator") and entry.message == "experiment finished":
            return entry.log_time, "emulator"
    window = summary.get("messages_lost", {}).get("window")
    return (float(window[1]), "window") if window else (None, "none")


def _errors(record, end: float | None) -> tuple[list[str], list[str]]:
    """The distinct errors on /diagnostics (level >= ERROR) up to ``end`` (all without an
    end), and those after it."""
    during, after = set(), set()
    for entry in record.diagnostics:
        if entry.level >= 2:
            text = f"{entry.name}: {entry.message}"
            (after if end is not None and entry.log_time > end else during).add(text)
    return sorted(during), sorted(after - during)


def _period(summary: Mapping[str, Any]) -> dict[str, Any]:
    decay = summary.get("decay", {})
    if "period_relative_difference" not in decay:
        return {"error": f"no decay fit: hybrid {decay.get('hybrid', {}).get('error', '?')}, "
                         f"ideal {decay.get('ideal', {}).get('error', '?')}"}
    return {"hybrid": decay["hybrid"]["period"], "ideal": decay["ideal"]["period"],
            "relative_difference": decay["period_relative_difference"],
            "within_3_percent": abs(decay["period_relative_difference"]) <= 0.03}


def rehearsal_figures(rig_summary: Mapping[str, Any], rig_bag: Path,
                      simulator_summary: Mapping[str, Any] | None) -> dict[str, Any]:
    """The figures of the module docstring, as a JSON-ready dict."""
    record = read_run(rig_bag)
    rates = _frame_rates(record)
    dropped = _last_value(record, "qtm_client", "dropped")
    frames = _last_value(record, "qtm_client", "frames")
    sent = _last_value(record, "rig_emulator", "qtm_frames_sent")
    run_end, run_end_source = _run_end(record, rig_summary)
    faults, after_run = _errors(record, run_end)
    safe = {topic: count for topic, count in
            rig_summary.get("safe_mode_commands_during_run", {}).items() if count}
    figures: dict[str, Any] = {
        "rig": {
            "period": _period(rig_summary),
            "pose_frames": {
                "frame_rate_hz_median": (sorted(rates)[len(rates) // 2] if rates else None),
                "frame_rate_hz_min": min(rates) if rates else None,
                "frames_received": int(frames) if frames is not None else None,
                "dropped": int(dropped) if dropped is not None else None,
                "frames_sent_by_qtm": int(sent) if sent is not None else None},
            "faults": faults,
            "errors_after_run": after_run,
            "run_end_source": run_end_source,
            "safe_mode_commands_during_run": safe,
            "no_fault": not faults and not safe,
            "latency_qtm_frame_to_rpdo": rig_summary.get("latency", {}).get(
                "shaft_angle_command_at_drive"),
            "forces_within_bounds": all(entry.get("within_bounds", False) for entry in
                                        rig_summary.get("forces", {}).values())},
    }
    if simulator_summary is not None:
        figures["simulator"] = {
            "period": _period(simulator_summary),
            "latency_pose_acquisition_to_drive": simulator_summary.get("latency", {}).get(
                "shaft_angle_command_at_drive")}
    return figures


def _latency_line(label: str, entry: Mapping[str, Any] | None) -> str:
    if not entry:
        return f"  {label}: not measured"
    return (f"  {label}: median {entry['median_ms']:.2f} ms, p99 {entry['p99_ms']:.2f} ms "
            f"({entry['count']} commands)")


def headline(figures: Mapping[str, Any]) -> list[str]:
    rig = figures["rig"]
    lines = ["rig rehearsal (qtm_client + canopen_bridge on the rig emulator):"]
    period = rig["period"]
    if "error" in period:
        lines.append(f"  natural period: {period['error']}")
    else:
        lines.append(f"  natural period: hybrid {period['hybrid']:.3f} s, ideal twin "
                     f"{period['ideal']:.3f} s, {period['relative_difference'] * 100:+.2f} % "
                     f"[{'ok' if period['within_3_percent'] else 'OUTSIDE'} 3 %]")
    frames = rig["pose_frames"]
    lines.append(f"  pose frames: {frames['frame_rate_hz_median']} Hz (min "
                 f"{frames['frame_rate_hz_min']}), {frames['frames_received']} received of "
                 f"{frames['frames_sent_by_qtm']} sent, {frames['dropped']} dropped")
    safe = rig["safe_mode_commands_during_run"]
    ended = {"emulator": "the emulator's end of experiment",
             "window": "release + experiment.duration (the emulator's end is not in the bag)",
             "none": "never released"}[rig["run_end_source"]]
    lines.append(f"  faults: {'none' if rig['no_fault'] else rig['faults']}"
                 + (f"; safe-pretension commands during the run {safe}" if safe else "")
                 + f" (the run ends at {ended})")
    lines.append(_latency_line("latency QTM frame time -> RPDO carrying theta_c",
                               rig["latency_qtm_frame_to_rpdo"]))
    simulator = figures.get("simulator")
    if simulator:
        sim_period = simulator["period"]
        lines.append("make demo (basin_sim):")
        if "error" not in sim_period:
            lines.append(f"  natural period: hybrid {sim_period['hybrid']:.3f} s, ideal twin "
                         f"{sim_period['ideal']:.3f} s, "
                         f"{sim_period['relative_difference'] * 100:+.2f} %")
        lines.append(_latency_line("latency pose acquisition -> theta_c at the drive",
                                   simulator["latency_pose_acquisition_to_drive"]))
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reathm_bringup.rehearsal",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="the demo-rig folder (rig/ and simulator/)")
    args = parser.parse_args(argv)
    rig_summary = json.loads((args.out / "rig/report/summary.json").read_text())
    simulator_file = args.out / "simulator/report/summary.json"
    simulator = json.loads(simulator_file.read_text()) if simulator_file.exists() else None
    figures = rehearsal_figures(rig_summary, args.out / "rig/bag", simulator)
    (args.out / "rehearsal.json").write_text(json.dumps(figures, indent=2, sort_keys=True))
    print("\n".join(headline(figures) + [f"  written: {args.out / 'rehearsal.json'}"]))
    rig = figures["rig"]
    ok = rig["no_fault"] and rig["period"].get("within_3_percent", False)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
