"""Benchmark: the real-time loop of the barge graph, against a bare DDS hop in the same run.

1. Baseline: two processes ping-pong a std_msgs/Float64 at 200 Hz over DDS with the
   executor the nodes use (EventsExecutor), for ``--baseline`` seconds: the round-trip time
   of one message pair is the floor of what a hop costs on this machine now.
2. The graph (``--graph``, default config/graphs/barge_surge_decay.yaml) as configured (the
   control computer's nodes composed as the layout says, real-time priorities), recorded,
   for a run of ``--duration`` seconds; while it runs, each process's CPU time is sampled
   from /proc.
3. With ``--compare-separate``: the same graph once more with every node a process of its
   own, for the CPU the composition saves (printed side by side).

Prints human-readable lines, then one JSON line: the baseline round trip (median, p99), the
graph's end-to-end latency pose -> theta_c at the drive (median, p99, from basin_sim's
diagnostics; the mocap delay of the simulator is in it) and per stage from the bag's stamps,
the allocation solve time in the graph, the CPU share of each node (percent of one core) and
of the whole graph (percent of the machine), the processing latency (pose delivery ->
theta_c at the drive: the at-drive age less the simulator's mocap delay; median, p99) and
the ratio of the loop period (5 ms) to its median, i.e. the room to spare, and the
safe-pretension episodes of the run (per winch, a run of consecutive safe-mode commands
stamped between release and the end of the experiment, from the bag). With
``--compare-separate`` the JSON carries the same figures of the one-process-per-node run under
``one_process_per_node``. ``--json OUT`` writes that JSON to a file too. Every per-cable table
(CPU per process, hops per winch controller, episodes per winch) has one row per cable of the
graph's rig, whatever their number (config/graphs/barge_surge_decay.yaml: 4 winches,
barge_surge_decay_8_winches.yaml: 8). Run from the repository root (ROS_DOMAIN_ID 44/45, apart
from the tests' 50-101; loopback):

    .venv/bin/python bench/loop.py [--graph config/graphs/G.yaml] [--duration 20] [--json OUT]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
import yaml

from reathm_bringup.bagdata import RunRecord, last_values, read_run
from reathm_bringup.graph import load_graph
from reathm_bringup.launch import GraphProcesses, graph_environment, resolve_executable
from reathm_bringup.report import summarise_run
from reathm_common.output import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")

PING = r'''
import sys, time, json
import rclpy
from rclpy.experimental import EventsExecutor
from std_msgs.msg import Float64
role, seconds = sys.argv[1], float(sys.argv[2])
rclpy.init()
node = rclpy.create_node("bench_" + role)
executor = EventsExecutor()
executor.add_node(node)
if role == "echo":
    publisher = node.create_publisher(Float64, "bench_pong", 10)
    node.create_subscription(Float64, "bench_ping", publisher.publish, 10)
    end = time.monotonic() + seconds + 5.0
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
else:
    publisher = node.create_publisher(Float64, "bench_ping", 10)
    trips = []
    node.create_subscription(Float64, "bench_pong",
                             lambda m: trips.append(time.perf_counter() - m.data), 10)
    node.create_timer(0.005, lambda: publisher.publish(Float64(data=time.perf_counter())))
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.1)
    print(json.dumps(trips[len(trips) // 10:]))
'''


def baseline_round_trip(seconds: float) -> dict:
    environment = graph_environment(44)
    echo = subprocess.Popen([sys.executable, "-c", PING, "echo", str(seconds)], env=environment)
    try:
        time.sleep(1.0)  # let the echo process start: a one-off start-up, not a measurement
        out = subprocess.run([sys.executable, "-c", PING, "ping", str(seconds)], env=environment,
                             capture_output=True, text=True, timeout=seconds + 60, check=True)
    finally:
        echo.terminate()
        echo.wait(10)
    trips = np.array(json.loads(out.stdout.strip().splitlines()[-1])) * 1e3
    if not trips.size:
        raise SystemExit(f"the baseline ping-pong got no reply in its {seconds:g} s (the two "
                         f"processes found each other later): give --baseline more seconds")
    return {"samples": int(trips.size), "median_ms": float(np.median(trips)),
            "p99_ms": float(np.percentile(trips, 99))}


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def run_graph(graph: Path, duration: float, workdir: Path, composed: bool = True) -> dict:
    short = workdir / "bench.yaml"
    short.write_text(yaml.safe_dump(
        {"/**": {"ros__parameters": {"experiment": {"duration": duration}}}}))
    layout = load_graph(graph, [short])
    if not composed:
        layout = layout.without_composition()
    processes = GraphProcesses(graph_environment(45), workdir / "logs")
    recorder = [resolve_executable("reathm_bringup", "reathm-record"), "--output",
                str(workdir / "bag"), "--ros-args", "-r", "__node:=reathm_recorder",
                "-r", f"__ns:={layout.namespace}"]
    for path in layout.parameter_files:
        recorder += ["--params-file", str(path)]
    for key, value in layout.derived_parameters:
        recorder += ["-p", f"{key}:={value}"]
    processes.start("reathm_recorder", recorder, layout.recorder_priority)
    for spec in layout.processes_for(None):
        processes.start_process(spec, layout.parameter_files)
    simulator = processes.process(layout.process_of("basin_sim"))
    cpu: dict[str, list[tuple[float, float]]] = {entry.spec_name: []
                                                 for entry in processes.running}
    try:
        while simulator.poll() is None:
            now = time.monotonic()
            for entry in processes.running:
                try:
                    cpu[entry.spec_name].append((now, cpu_seconds(entry.process.pid)))
                except (FileNotFoundError, ProcessLookupError):
                    pass
            time.sleep(0.5)
            if processes.failed():
                raise RuntimeError(f"a node failed: {processes.failed()}"
                                   + _log_tails(workdir / "logs", processes.failed()))
    finally:
        processes.stop(keep_last=1)
    # CPU over the last `duration` seconds (start-up imports excluded)
    shares = {}
    for name, samples in cpu.items():
        samples = [s for s in samples if s[0] >= samples[-1][0] - duration] if samples else []
        if len(samples) >= 2:
            shares[name] = (100.0 * (samples[-1][1] - samples[0][1])
                            / (samples[-1][0] - samples[0][0]))
    record = read_run(workdir / "bag")
    summary = summarise_run(record)
    parameters = layout.parameters()
    mocap_delay = float(parameters.get("sim.mocap.delay", 0.01))
    drive = summary["latency"]["shaft_angle_command_at_drive"]
    end = (summary["release_time"] + duration if summary.get("release_time") is not None
           else None)
    return {"summary": summary, "cpu_percent_of_one_core": shares,
            "graph_cpu_percent_of_machine": sum(shares.values()) / os.cpu_count(),
            "mocap_delay_ms": mocap_delay * 1e3, "hops": hop_breakdown(record),
            "cables": len(parameters["rig.cable_names"]),
            # processing: pose delivery -> theta_c at the drive (the mocap delay taken out)
            "processing_median_ms": drive["median_ms"] - mocap_delay * 1e3,
            "processing_p99_ms": drive["p99_ms"] - mocap_delay * 1e3,
            "safe_pretension_episodes": safe_pretension_episodes(
                record, summary.get("release_time"), end),
            "safe_pretension_reasons": safe_pretension_reasons(record),
            "pose_lateness": pose_lateness(record)}


def pose_lateness(record: RunRecord) -> dict:
    """How late the simulator sent each pose after its instant (acquisition + mocap delay),
    median and p99 over the last minute since release, from basin_sim's last /diagnostics values:
    the part of the processing figure that is the simulator's, before the first hop."""
    found = last_values(record, "basin_sim", "pose_lateness_median_ms")
    if not found:
        return {}
    values = found[-1]
    return {"median_ms": float(values["pose_lateness_median_ms"]),
            "p99_ms": float(values["pose_lateness_p99_ms"]),
            # the timer's first ticks, median lateness per judgement (made again after
            # each one off phase: reathm_common.grid_phase)
            "tick_phase_ms": [float(value) for value in
                              values.get("tick_phase_lateness_ms", "").split()]}


def safe_pretension_reasons(record: RunRecord) -> dict[str, int]:
    """Why the winch controllers held safe pretension: each distinct /diagnostics message
    of theirs that starts with "safe pretension" (the measured ages taken out, so one text an
    episode's cause), with how many statuses carried it over the whole run (a status goes out
    at each change and once a second while it lasts)."""
    reasons: dict[str, int] = {}
    for entry in record.diagnostics:
        if entry.name.startswith("winch_controller") and \
                entry.message.startswith("safe pretension"):
            reasons[entry.message] = reasons.get(entry.message, 0) + 1
    return dict(sorted(reasons.items(), key=lambda item: -item[1]))


def safe_pretension_episodes(record: RunRecord, start: float | None,
                             end: float | None) -> dict[str, int]:
    """Per winch command topic, how many times the controller went into safe pretension while
    the experiment ran: runs of consecutive commands with ``safe_mode`` set (a safe-pretension
    command carries the time it was computed, a normal one its pose's stamp), among the
    commands stamped in [start, end] (the report's ``safe_mode_commands_during_run`` counts
    the commands of the same window). No release (start None): every command counts."""
    episodes = {}
    for topic in sorted(record.topics):
        if not (topic.startswith("/reathm/winch/") and topic.endswith("/command")):
            continue
        series = record.series(topic)
        order = np.argsort(series.stamp, kind="stable")
        stamps = series.stamp[order]
        safe = series.values["safe_mode"].astype(bool)[order]
        inside = np.ones(stamps.size, dtype=bool)
        if start is not None:
            inside &= stamps >= start
        if end is not None:
            inside &= stamps <= end
        safe = safe[inside]
        # an episode starts at a safe command whose predecessor (in the window) was not safe
        episodes[topic] = int(np.count_nonzero(safe & ~np.r_[False, safe[:-1]]))
    return episodes


def _log_tails(log_dir: Path, failed: list[tuple[str, int]], lines: int = 15) -> str:
    """The last lines of each failed process's log (the run's folder is temporary)."""
    text = ""
    for name, _ in failed:
        path = log_dir / f"{name}.log"
        if path.is_file():
            tail = path.read_text(errors="replace").splitlines()[-lines:]
            text += f"\n--- {path.name}\n" + "\n".join(tail)
    return text


#: The chain, hop by hop: the node (its /diagnostics status name starts with it) and the topic
#: it reads (whose age the bag gives at the recorder's reception, i.e. about when published).
CHAIN = (("numerical_substructure", "/reathm/platform/pose"),
         ("load_reference", "/reathm/load/numerical"),
         ("force_allocation", "/reathm/load/reference"),
         ("winch_controller", "/reathm/cables/target"))


def _median_p99(values: np.ndarray) -> dict:
    values = values[np.isfinite(values)] * 1e3
    if not values.size:
        return {}
    return {"median_ms": float(np.median(values)), "p99_ms": float(np.percentile(values, 99))}


def hop_breakdown(record) -> list[dict]:
    """Per hop of the chain: the input's age in the bag, and the node's own HopTiming (its
    last /diagnostics values): age at the callback's start, core, publish (median, p99)."""
    last_values: dict[str, dict[str, str]] = {}
    for entry in record.diagnostics:
        if "hop_samples" in entry.values:
            last_values[entry.name.split(":")[0]] = entry.values
    hops = []
    for node, topic in CHAIN:
        bag_age = (_median_p99(record.series(topic).age) if topic in record.topics else {})
        for name in sorted(name for name in last_values if name.startswith(node)):
            values = last_values[name]
            hops.append({"node": name, "input": topic, "input_age_in_bag": bag_age, **{
                stage: {"median_ms": float(values[f"hop_{stage}_median_ms"]),
                        "p99_ms": float(values[f"hop_{stage}_p99_ms"])}
                for stage in ("age_at_start", "core", "publish")}})
    commands = [series.age for topic, series in record.topics.items()
                if topic.startswith("/reathm/winch/") and topic.endswith("/command")]
    if commands:
        hops.append({"node": "(the commands, in the bag)", "input": "winch/*/command",
                     "input_age_in_bag": _median_p99(np.concatenate(commands))})
    return hops


def print_hops(hops: list[dict]) -> None:
    print("per hop, median / p99 ms: input age in the bag | age at callback start | core | "
          "publish")
    for hop in hops:
        cells = [hop.get(key, {}) for key in ("input_age_in_bag", "age_at_start", "core",
                                               "publish")]
        text = " | ".join(f"{cell['median_ms']:7.3f} / {cell['p99_ms']:7.3f}" if cell
                          else f"{'-':>17s}" for cell in cells)
        print(f"  {hop['node'][:34]:34s} {text}")


def _nonzero(counts: dict[str, int]) -> dict[str, int]:
    return {name: count for name, count in counts.items() if count}


def interpreter_speed_us() -> float:
    """us per ``sum(range(1000))``, best of five rounds: this VM's Python speed varies about
    2x within a day (11-24 us seen on 2026-12-25), so figures of runs compare only at the
    same speed; printed at the start and end of every run."""
    return min(timeit.repeat("sum(range(1000))", number=2000, repeat=5)) / 2000 * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0, help="decay run, s after release")
    parser.add_argument("--baseline", type=float, default=10.0, help="ping-pong run, s")
    parser.add_argument("--compare-separate", action="store_true",
                        help="also run every node as a process of its own")
    parser.add_argument("--graph", type=Path,
                        default=ROOT / "config/graphs/barge_surge_decay.yaml",
                        help="the graph layout (default the barge surge decay)")
    parser.add_argument("--json", type=Path, help="write the JSON result to this file too")
    args = parser.parse_args()
    # This machine may run other work: the load average says how much, next to the figures.
    load_at_start = list(os.getloadavg())
    speed_at_start = interpreter_speed_us()
    print(f"interpreter speed: sum(range(1000)) {speed_at_start:.1f} us")
    baseline = baseline_round_trip(args.baseline)
    print(f"baseline DDS round trip (2 hops): median {baseline['median_ms']:.3f} ms, "
          f"p99 {baseline['p99_ms']:.3f} ms")
    with tempfile.TemporaryDirectory() as directory:
        graph = run_graph(args.graph, args.duration, Path(directory))
    separate, separate_failure = None, None
    if args.compare_separate:
        # A run of every node as its own process that fails (on a loaded 2-core machine the
        # 8-winch graph's twelve processes did not always close the loop within the start
        # timeout) is reported as such; the composed run's figures stand.
        try:
            with tempfile.TemporaryDirectory() as directory:
                separate = run_graph(args.graph, args.duration, Path(directory), composed=False)
        except RuntimeError as error:
            separate_failure = str(error)
            print(f"one process per node: FAILED: {separate_failure}")
    summary = graph["summary"]
    latency = summary["latency"]
    mocap_delay = graph["mocap_delay_ms"]
    drive = latency["shaft_angle_command_at_drive"]
    processing = graph["processing_median_ms"]
    processing_p99 = graph["processing_p99_ms"]
    shares = graph["cpu_percent_of_one_core"]
    total = graph["graph_cpu_percent_of_machine"]
    for name, share in sorted(shares.items(), key=lambda item: -item[1]):
        print(f"  cpu {name:28s} {share:5.1f} % of one core")
    print(f"graph cpu: {total:.1f} % of this {os.cpu_count()}-core machine")
    separate_total = None
    if separate is not None:
        separate_shares = separate["cpu_percent_of_one_core"]
        separate_total = sum(separate_shares.values()) / os.cpu_count()
        for name, share in sorted(separate_shares.items(), key=lambda item: -item[1]):
            print(f"  cpu (one process per node) {name:28s} {share:5.1f} % of one core")
        print(f"graph cpu, one process per node: {separate_total:.1f} % of this machine "
              f"(composed: {total:.1f} %)")
        separate_drive = separate["summary"]["latency"]["shaft_angle_command_at_drive"]
        print(f"pose -> theta_c at the drive, one process per node: median "
              f"{separate_drive['median_ms']:.2f} ms, p99 {separate_drive['p99_ms']:.2f} ms "
              f"(composed: {drive['median_ms']:.2f}, {drive['p99_ms']:.2f} ms); processing "
              f"{separate['processing_median_ms']:.2f} ms, p99 "
              f"{separate['processing_p99_ms']:.2f} ms (composed: {processing:.2f}, "
              f"{processing_p99:.2f} ms)")
        print(f"safe-pretension episodes, one process per node: "
              f"{sum(separate['safe_pretension_episodes'].values())} "
              f"{_nonzero(separate['safe_pretension_episodes'])}")
    lateness = graph["pose_lateness"]
    if lateness:
        print(f"the simulator's pose out after its instant: median {lateness['median_ms']:.3f} "
              f"ms, p99 {lateness['p99_ms']:.3f} ms (its timer's first ticks, median lateness "
              f"of the tick: {lateness['tick_phase_ms']} ms)")
    print_hops(graph["hops"])
    print(f"pose -> theta_c at the drive: median {drive['median_ms']:.2f} ms, "
          f"p99 {drive['p99_ms']:.2f} ms "
          f"(of which mocap delay {mocap_delay:.0f} ms); processing {processing:.2f} ms, "
          f"p99 {processing_p99:.2f} ms")
    speed_at_end = interpreter_speed_us()
    print(f"interpreter speed: sum(range(1000)) {speed_at_start:.1f} us at the start, "
          f"{speed_at_end:.1f} us at the end")
    episodes = graph["safe_pretension_episodes"]
    print(f"{graph['cables']} winches; safe-pretension episodes during the "
          f"{args.duration:g} s run: {sum(episodes.values())} {_nonzero(episodes)}")
    result = {
        "benchmark": "loop", "graph": str(args.graph), "duration_s": args.duration,
        "cpus": os.cpu_count(), "cables": graph["cables"],
        "load_average_at_start": load_at_start, "load_average_at_end": list(os.getloadavg()),
        "interpreter_speed_us": [speed_at_start, speed_at_end],
        "baseline_round_trip": baseline,
        "latency_at_drive": drive,
        "latency_recorded": {stage: {k: v for k, v in value.items() if k != "count"}
                             for stage, value in latency.items()},
        "processing_median_ms": processing,
        "processing_p99_ms": processing_p99,
        "hops_in_chain": 5,
        "processing_per_hop_vs_baseline_half_trip": processing / 5 / (baseline["median_ms"] / 2),
        "room_to_spare_period_over_processing": 5.0 / processing,
        "hops": graph["hops"],
        "simulator_pose_lateness": graph["pose_lateness"],
        "allocation": summary.get("allocation"),
        "cpu_percent_of_one_core": shares,
        "graph_cpu_percent_of_machine": total,
        "graph_cpu_percent_of_machine_one_process_per_node": separate_total,
        "period_relative_difference": summary.get("decay", {}).get("period_relative_difference"),
        "safe_pretension_episodes": episodes,
        "safe_pretension_episodes_total": sum(episodes.values()),
        "safe_mode_commands_during_run": summary.get("safe_mode_commands_during_run"),
        "safe_pretension_reasons": graph["safe_pretension_reasons"],
        "one_process_per_node": {"failed": separate_failure} if separate_failure else
        None if separate is None else {
            "processing_median_ms": separate["processing_median_ms"],
            "processing_p99_ms": separate["processing_p99_ms"],
            "latency_at_drive": separate["summary"]["latency"]["shaft_angle_command_at_drive"],
            "graph_cpu_percent_of_machine": separate_total,
            "cpu_percent_of_one_core": separate["cpu_percent_of_one_core"],
            "safe_pretension_episodes": separate["safe_pretension_episodes"],
            "safe_pretension_episodes_total": sum(separate["safe_pretension_episodes"].values()),
            "safe_pretension_reasons": separate["safe_pretension_reasons"],
            "hops": separate["hops"]},
    }
    print(json.dumps(result))
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
