"""reathm-demo-hosts: the graph across the lab's computers as network namespaces, under link
conditions (``make demo-hosts``, issue 15).

For each condition of a hosts file (``config/hosts/demo_hosts.yaml``): the hosts of
:mod:`reathm_bringup.lab_hosts` (one network namespace per computer role), joined by a kernel
bridge (the plain network) or by the project's relay (:mod:`reathm_bringup.link_relay`:
delay, jitter, loss, a cut link; ``tc netem`` is not available here); on each host the
graph's own ``reathm-launch GRAPH --role R``, as a lab runs one per computer, the recorder on
the control host; a cut sent to the relay a set time after the simulator released the
platform. Writes ``<out>/<condition>/{bag,report,logs,hosts.json}`` and ``<out>/summary.json``
with, per condition: end-to-end latency from the stamps, per-hop latency, messages lost per
topic, the fidelity cost (decay period and damping against the ideal twin), the delay
compensation's horizon, the veths' packet counters (the proof that DDS went over the links,
not through shared memory), the relay's counters and own latency, and a cut's episode; then
the issue's checks, each with its figure, and exit status 1 when one fails (a condition that
could not run is recorded with its error, and the next one runs). An added delay is judged
on the hop that crosses the delayed link (:func:`delay_rises`), the end-to-end rise reported
beside it: on one shared machine every other hop's CPU contention differs between runs.

Every host's DDS stays on the hosts' own subnet (198.18.15.0/24, inside the namespaces only),
UDP only, on the run's ROS_DOMAIN_ID; the namespaces are removed after each condition, also
after a failure.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import select
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reathm_bringup.bagdata import read_run, release_time
from reathm_bringup.graph import load_graph
from reathm_bringup.lab_hosts import (
    HOST_ROLES, LabHosts, counter_difference, unavailable_reason,
)
from reathm_bringup.launch import resolve_executable
from reathm_bringup.link_relay import parse_policy
from reathm_bringup.network_figures import cut_episode
from reathm_bringup.report import headline, write_report
from reathm_common.known_keys import closest_key
from reathm_common.output import StagedOutputs
from reathm_common.params import (
    KeyRecorder, ParameterError, get_choice, get_float, get_int, get_str, get_str_array,
    load_parameter_file,
)

__all__ = ["Condition", "HostsPlan", "load_plan", "run_condition", "condition_figures",
           "delay_rises", "checks", "main"]

#: The released run's end: the simulator's launch exits; beyond this after its start the
#: condition fails (s on top of the experiment's duration and start timeout).
RUN_MARGIN = 120.0
#: Where the period must be against the twin's, with no condition (issue 15), relative.
PERIOD_TOLERANCE = 0.03
#: The rise of the latency with the added delay must be within this of it, s.
DELAY_RISE_TOLERANCE = 0.002
#: A loop topic "at its rate": at most this share of its samples missing at the recorder.
RATE_TOLERANCE = 0.02
#: s, the relay must say it is ready (or answer a command) within this.
RELAY_ANSWER_TIMEOUT = 30.0
#: The hop of the chain that crosses a host's link on its way out (network_figures.HOPS'
#: messages): what the host sends there is what a delay on its link holds.
HOP_SENT_BY = {"simulator": "pose", "numerical": "w_I", "control": "theta_c"}
#: Roles a graph must have here: the simulator ends the run, the control host records.
REQUIRED_ROLES = ("simulator", "control")
#: A condition's name is a folder of the run: letters, digits, underscores.
_CONDITION_NAME = re.compile(r"[a-z0-9_]+")


@dataclass(frozen=True)
class Condition:
    name: str
    description: str
    switch: str                             # bridge | relay
    policies: tuple[str, ...] = ()          # link_relay --policy texts
    cut_link: str | None = None
    cut_after_release: float = 0.0          # s
    cut_seconds: float = 0.0                # s
    parameter_files: tuple[Path, ...] = ()  # more parameter files for this condition

    @property
    def added_delays(self) -> dict[str, float]:
        """s per link of a pure delay (no jitter, no loss): what the latency must rise by."""
        delays = {}
        for text in self.policies:
            link, policy = parse_policy(text)
            if policy.delay and not policy.jitter and not policy.loss:
                delays[link] = policy.delay
        return delays

    @property
    def mechanism(self) -> str:
        if self.switch == "bridge":
            return "kernel bridge in the switch namespace (no condition added)"
        parts = []
        for text in self.policies:
            link, policy = parse_policy(text)
            parts.append(f"{policy.describe()} on the frames the {link} host sends")
        if self.cut_link:
            parts.append(f"{self.cut_link} host's link cut for {self.cut_seconds:g} s, "
                         f"{self.cut_after_release:g} s after the release (frames from and "
                         f"to it dropped)")
        return ("reathm_bringup.link_relay (user-space AF_PACKET relay in the switch "
                "namespace): " + ("; ".join(parts) or "forwarding only"))


@dataclass(frozen=True)
class HostsPlan:
    graph: Path
    conditions: tuple[Condition, ...]
    seed: int = 1
    relay_realtime_priority: int = 0
    parameter_files: tuple[Path, ...] = ()
    available: dict[str, Condition] = field(default_factory=dict)


def load_plan(path: str | Path) -> HostsPlan:
    """Read a hosts file (``config/hosts/*.yaml``, node ``reathm_demo_hosts``): the graph,
    the conditions run by default (``hosts.conditions``) and every condition it defines
    (``hosts.available``), each ``hosts.<name>.*``. ParameterError naming the key for
    anything wrong, an unknown (misspelt) key and a missing file included."""
    path = Path(path)
    given = load_parameter_file(path, "reathm_demo_hosts")
    params = KeyRecorder(given)
    graph = (path.parent / get_str(params, "hosts.graph")).resolve()
    if not graph.is_file():
        raise ParameterError("hosts.graph", f"no such graph layout file: {graph}")
    extra = _files(params, path, "hosts.parameter_files")
    try:
        roles = load_graph(graph, extra).roles
    except ParameterError as error:
        raise ParameterError("hosts.graph", f"{graph}: {error}") from None
    strange = [role for role in roles if role not in HOST_ROLES]
    missing = [role for role in REQUIRED_ROLES if role not in roles]
    if strange or missing:
        raise ParameterError("hosts.graph", f"roles {list(roles)}: every one of {HOST_ROLES} "
                                            f"(no host for {strange}), with {missing} too")
    available: dict[str, Condition] = {}
    for name in get_str_array(params, "hosts.available", min_length=1):
        if not _CONDITION_NAME.fullmatch(name):
            raise ParameterError("hosts.available", f"{name!r}: a name of a-z, 0-9 and _")
        available[name] = _condition(params, path, name)
    default = get_str_array(params, "hosts.conditions", min_length=1)
    for name in default:
        if name not in available:
            raise ParameterError("hosts.conditions", f"{name!r} is not in hosts.available")
    plan = HostsPlan(graph, tuple(available[name] for name in default),
                     get_int(params, "hosts.seed", 1),
                     get_int(params, "hosts.relay_realtime_priority", 0, minimum=0,
                             maximum=99), extra, available)
    for key in sorted(given):
        if key not in params.asked:
            near = closest_key(key, params.asked)
            raise ParameterError(key, "unknown key" + (f" (did you mean '{near}'?)"
                                                      if near else ""))
    return plan


def _files(params, path: Path, key: str) -> tuple[Path, ...]:
    files = tuple((path.parent / file).resolve() for file in get_str_array(params, key, []))
    for file in files:
        if not file.is_file():
            raise ParameterError(key, f"no such file: {file}")
    return files


def _condition(params, path: Path, name: str) -> Condition:
    """One ``hosts.<name>.*`` condition (load_plan)."""
    key = f"hosts.{name}."
    switch = get_choice(params, key + "switch", ("bridge", "relay"))
    policies = tuple(get_str_array(params, key + "policies", []))
    for index, text in enumerate(policies):
        try:
            link, _ = parse_policy(text)
        except ValueError as error:
            raise ParameterError(f"{key}policies[{index}]", str(error)) from None
        if link not in HOST_ROLES:
            raise ParameterError(f"{key}policies[{index}]",
                                 f"link {link!r} is not a host, one of {HOST_ROLES}")
    links = [parse_policy(text)[0] for text in policies]
    if len(set(links)) != len(links):
        raise ParameterError(key + "policies", f"one policy per link, got {list(policies)}")
    cut_link = (get_choice(params, key + "cut.link", HOST_ROLES)
                if key + "cut.link" in params else None)
    after = get_float(params, key + "cut.after_release", 0.0, minimum=0.0)
    seconds = get_float(params, key + "cut.seconds", 0.0, minimum=0.0, maximum=60.0)
    if cut_link is not None and seconds <= 0.0:
        raise ParameterError(key + "cut.seconds", f"a cut lasts > 0 s, got {seconds}")
    if (policies or cut_link) and switch != "relay":
        raise ParameterError(key + "switch", "a link condition needs the relay")
    description = get_str(params, key + "description", name.replace("_", " "))
    return Condition(name, description, switch, policies, cut_link, after, seconds,
                     _files(params, path, key + "parameter_files"))


def _relay_event(relay: subprocess.Popen, log: Path,
                 timeout: float = RELAY_ANSWER_TIMEOUT) -> dict[str, Any]:
    """The relay's next event line (JSON on its stdout), within ``timeout``."""
    ready, _, _ = select.select([relay.stdout], [], [], timeout)
    line = relay.stdout.readline() if ready else b""
    try:
        event = json.loads(line)
    except ValueError:
        event = None
    if not isinstance(event, dict) or event.get("event") == "error":
        raise RuntimeError(f"the relay gave {line!r} (exit {relay.poll()}; see {log})")
    return event


def _wait_for_line(path: Path, text: str, process: subprocess.Popen, timeout: float) -> bool:
    """Wait until ``text`` appears in the log ``path`` (True), ``process`` ends or
    ``timeout`` passes (False). The log is the event: it is read as it grows."""
    deadline = time.monotonic() + timeout
    offset = 0
    while time.monotonic() < deadline and process.poll() is None:
        if path.is_file():
            with path.open("rb") as log:
                log.seek(offset)
                chunk = log.read()
            if text.encode() in chunk:
                return True
            offset += max(0, len(chunk) - len(text))
        time.sleep(0.05)
    return False


def _stop(process: subprocess.Popen, timeout: float = 30.0) -> int:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


def run_condition(plan: HostsPlan, condition: Condition, out: Path, domain_id: int,
                  parameter_files: Sequence[Path] = ()) -> dict[str, Any]:
    """Run the graph across the hosts under ``condition`` into ``out`` (replaced); returns
    the facts of the run (``hosts.json``): counters, relay events and stats, exit codes."""
    if out.exists():
        shutil.rmtree(out)
    (out / "logs").mkdir(parents=True)
    files = [*plan.parameter_files, *condition.parameter_files, *parameter_files]
    layout = load_graph(plan.graph, files)
    params = layout.parameters()
    duration = get_float(params, "experiment.duration")
    start_timeout = get_float(params, "experiment.start_timeout", 60.0)
    if condition.cut_link and condition.cut_after_release + condition.cut_seconds >= duration:
        raise RuntimeError(f"the cut ({condition.cut_after_release:g} s after the release, "
                           f"{condition.cut_seconds:g} s) does not end within the "
                           f"{duration:g} s experiment")
    launch = resolve_executable("reathm_bringup", "reathm-launch")
    facts: dict[str, Any] = {"condition": condition.name, "mechanism": condition.mechanism,
                             "switch": condition.switch, "policies": list(condition.policies),
                             "domain_id": domain_id, "graph": str(plan.graph),
                             "parameter_files": [str(f) for f in files]}
    # The positioning computer runs the nodes of role positioning, when the graph has any
    # (the barge graph's motion capture is the simulator's).
    roles = [role for role in ("control", "numerical", "positioning", "simulator")
             if role in layout.roles]
    logs = out / "logs"
    with LabHosts(switch=condition.switch) as hosts, contextlib.ExitStack() as files_open:
        facts["namespaces"] = {role: host.namespace for role, host in hosts.hosts.items()}
        facts["addresses"] = {role: host.address for role, host in hosts.hosts.items()}
        facts["interfaces"] = {role: hosts.interfaces(role) for role in hosts.hosts}
        facts["stale_namespaces_removed"] = hosts.removed_stale
        relay = None
        if condition.switch == "relay":
            relay = hosts.popen("switch", hosts.relay_command(
                condition.policies, plan.seed, out / "relay_stats.json",
                plan.relay_realtime_priority), os.environ, stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=files_open.enter_context((logs / "relay.log").open("wb")))
            if _relay_event(relay, logs / "relay.log")["event"] != "ready":
                raise RuntimeError("the relay did not start")
        before = hosts.counters()
        launches: dict[str, subprocess.Popen] = {}
        for role in roles:
            command = [launch, str(plan.graph), "--role", role, "--domain-id", str(domain_id),
                       "--log-dir", str(logs / role)]
            if role == "control":
                command += ["--record", str(out / "bag")]
            for file in files:
                command += ["--params-file", str(file)]
            launches[role] = hosts.popen(
                role, command, hosts.host_environment(role, os.environ, domain_id),
                files_open.enter_context((logs / f"launch_{role}.log").open("wb")))
        simulator = launches["simulator"]
        events = []
        try:
            if condition.cut_link:
                released = _wait_for_line(logs / "simulator" / "basin_sim.log",
                                          "platform released", simulator, start_timeout + 30)
                if not released:
                    raise RuntimeError("the simulator never released the platform")
                # The cut's moment in the experiment's plan (not a synchronisation).
                time.sleep(condition.cut_after_release)
                relay.stdin.write((json.dumps({"cut": condition.cut_link,
                                               "seconds": condition.cut_seconds})
                                   + "\n").encode())
                relay.stdin.flush()
                events.append(_relay_event(relay, logs / "relay.log"))
            simulator.wait(duration + start_timeout + RUN_MARGIN)
        finally:
            codes = {"simulator": _stop(simulator)}
            for role in reversed(roles):     # the control host (the recorder) last
                if role != "simulator":
                    codes[role] = _stop(launches[role])
            after = hosts.counters()
            if relay is not None:
                relay.stdin.close()
                _stop(relay)
        facts["exit_codes"] = codes
        facts["counters_before"], facts["counters_after"] = before, after
        facts["veth_packets"] = counter_difference(before, after)
        facts["relay_events"] = events
        if relay is not None and (out / "relay_stats.json").is_file():
            facts["relay"] = json.loads((out / "relay_stats.json").read_text())
    with StagedOutputs() as outputs:
        outputs.write_text(out / "hosts.json", json.dumps(facts, indent=2, sort_keys=True))
    return facts


def _experiment_end(record) -> float | None:
    released = release_time(record)
    duration = record.parameters.get("experiment.duration")
    return None if released is None or duration is None else released + float(duration)


def _stale_timeout(params: Mapping[str, Any], cable: str) -> float:
    from reathm_winch_driver.config import controller_config_from_params
    return controller_config_from_params(params, cable).safety.target_timeout


def condition_figures(condition: Condition, facts: Mapping[str, Any],
                      summary: Mapping[str, Any], bag: Path) -> dict[str, Any]:
    """Issue 15's figures of one condition, from its report's summary and its facts."""
    latency = summary.get("latency", {})
    decay = summary.get("decay", {})
    lost = summary.get("messages_lost", {})
    figures: dict[str, Any] = {
        "description": condition.description, "mechanism": condition.mechanism,
        "transport": summary.get("transport"),
        "loop_closed": summary.get("release_time") is not None
        and facts.get("exit_codes", {}).get("simulator") == 0,
        "end_to_end_latency": {
            "pose_to_theta_c_at_drive": latency.get("shaft_angle_command_at_drive"),
            "pose_to_theta_c_recorded": latency.get("shaft_angle_command")},
        "recorder_stage_ages": {stage: latency.get(stage) for stage in
                                ("pose", "numerical_load", "load_reference", "cable_target")},
        "hop_latency": summary.get("hop_latency"),
        "messages_lost": {topic: {key: entry[key] for key in ("lost", "received", "rate_hz")}
                          for topic, entry in lost.get("topics", {}).items()},
        "messages_expected_per_topic": lost.get("expected"),
        "fidelity": {
            "coordinate": decay.get("coordinate"),
            "period_hybrid_s": decay.get("hybrid", {}).get("period"),
            "period_twin_s": decay.get("ideal", {}).get("period"),
            "period_relative_difference": decay.get("period_relative_difference"),
            "damping_hybrid": decay.get("hybrid", {}).get("damping"),
            "damping_twin": decay.get("ideal", {}).get("damping"),
            "damping_relative_difference": decay.get("damping_relative_difference")},
        "delay_compensation_horizon": summary.get("load_reference_horizon"),
        "forces": summary.get("forces"),
        "veth_packets": {role: {key: value[key] for key in ("rx_packets", "tx_packets")}
                         for role, value in facts.get("veth_packets", {}).items()},
    }
    relay = facts.get("relay")
    if relay:
        figures["relay"] = {"own_latency": relay["relay_latency"],
                            "links": {name: {key: link[key] for key in (
                                "policy_text", "sent_by_host", "lost", "cut_dropped_from",
                                "overflow", "delayed", "delivered_to_host", "cut_dropped_to",
                                "send_dropped", "send_errors", "receive_errors")}
                                for name, link in relay["links"].items()}}
    if condition.cut_link and facts.get("relay_events"):
        event = facts["relay_events"][0]
        record = read_run(bag)
        params = record.parameters
        from reathm_common.rig import rig_from_params
        rig = rig_from_params(params)
        figures["cut"] = cut_episode(
            record, event["start_wall"], event["end_wall"],
            stale_timeout=_stale_timeout(params, rig.cable_names[0]),
            safe_pretension=rig.safe_pretension,
            force_bounds=(float(min(rig.force_min)), float(max(rig.force_max))),
            until=_experiment_end(record))
    return figures


def _traffic_crossed(figures: Mapping[str, Any]) -> tuple[bool, str]:
    """The numerical host's link carried at least one frame per pose sample in and per w_I
    out that the recorder saw: DDS went over the veth, not through shared memory."""
    packets = figures["veth_packets"].get("numerical", {})
    lost = figures["messages_lost"]
    w_i = lost.get("/reathm/load/numerical", {}).get("received", 0)
    ok = packets.get("tx_packets", 0) >= w_i > 0 and packets.get("rx_packets", 0) >= w_i
    return ok, (f"numerical host's lab0: {packets.get('rx_packets')} packets in, "
                f"{packets.get('tx_packets')} out; the recorder has {w_i} w_I samples")


def _median(entry: Mapping[str, Any], key: str) -> float | None:
    return (entry["end_to_end_latency"].get(key) or {}).get("median_ms")


def _hop_increments(entry: Mapping[str, Any]) -> dict[str, float | None]:
    return {hop["message"]: hop.get("increment_median_ms")
            for hop in (entry.get("hop_latency") or {}).get("hops", [])}


def _difference(after: float | None, before: float | None) -> float | None:
    return None if after is None or before is None else after - before


def delay_rises(figures: Mapping[str, Mapping[str, Any]],
                conditions: Mapping[str, Condition]) -> dict[str, Any]:
    """Per condition of a pure added delay, how the latency rose against ``relay_none`` (the
    same relay without a condition; else the kernel bridge's ``none``), all in ms: on the
    hop that crosses the delayed link (:data:`HOP_SENT_BY`: w_I for the numerical host, its
    median input age at the receiving node less the sending node's), end to end (pose ->
    theta_c at the drive and at the recorder, medians), and the delay compensation's horizon.
    The hop is what the delay acts on alone; the end-to-end rise is that hop's plus every
    other hop's change between the two runs (on one shared machine, their CPU contention:
    the same rise as the hop's when the machine was as busy in both), so the hop's rise is
    judged and the end-to-end one reported beside it."""
    baseline_name = "relay_none" if "relay_none" in figures else "none"
    baseline, bridge = figures.get(baseline_name), figures.get("none")
    rises: dict[str, Any] = {}
    for name, entry in figures.items():
        condition = conditions.get(name)
        if condition is None or not condition.added_delays or baseline is None:
            continue
        link, added = next(iter(condition.added_delays.items()))
        hop = HOP_SENT_BY.get(link)
        base_hops, hops = _hop_increments(baseline), _hop_increments(entry)
        others = {message: _difference(value, base_hops.get(message))
                  for message, value in hops.items() if message != hop}
        horizon = (entry.get("delay_compensation_horizon") or {}).get("median_s")
        base_horizon = (baseline.get("delay_compensation_horizon") or {}).get("median_s")
        rises[name] = {
            "baseline": baseline_name, "link": link, "added_ms": added * 1e3, "hop": hop,
            "hop_rise_ms": _difference(hops.get(hop), base_hops.get(hop)),
            "other_hops_rise_ms": others,
            "end_to_end_at_drive_rise_ms": _difference(
                _median(entry, "pose_to_theta_c_at_drive"),
                _median(baseline, "pose_to_theta_c_at_drive")),
            "end_to_end_recorded_rise_ms": _difference(
                _median(entry, "pose_to_theta_c_recorded"),
                _median(baseline, "pose_to_theta_c_recorded")),
            "end_to_end_at_drive_over_bridge_ms": None if bridge is None else _difference(
                _median(entry, "pose_to_theta_c_at_drive"),
                _median(bridge, "pose_to_theta_c_at_drive")),
            "horizon_rise_ms": None if horizon is None or base_horizon is None
            else (horizon - base_horizon) * 1e3}
    return rises


def _format(value: float | None, unit: str = " ms") -> str:
    """A signed figure: ms to 0.01, s to 0.001; n/a for None."""
    digits = 3 if unit == " s" else 2
    return "n/a" if value is None else f"{value:+.{digits}f}{unit}"


def checks(figures: Mapping[str, Mapping[str, Any]],
           conditions: Mapping[str, Condition]) -> list[dict[str, Any]]:
    """The issue's acceptance checks over the conditions that ran (``figures``; a condition
    that failed to run fails its check), each with its figure; ``conditions`` by name (their
    added delays say what the latency must rise by)."""
    results = []

    def check(condition: str, what: str, ok: bool, figure: str) -> None:
        results.append({"condition": condition, "check": what, "ok": bool(ok),
                        "figure": figure})

    ran = {}
    for name, entry in figures.items():
        if "error" in entry:
            check(name, "the condition ran", False, entry["error"])
            continue
        ran[name] = entry
        ok, text = _traffic_crossed(entry)
        check(name, "DDS traffic crossed the veths (UDP only)", ok, text)
        check(name, "the loop closed and the run finished", entry["loop_closed"],
              f"release {'seen' if entry['loop_closed'] else 'missing'}")
    plain = ran.get("none")
    if plain:
        rates = {topic: value["rate_hz"] for topic, value in plain["messages_lost"].items()}
        expected = plain["messages_expected_per_topic"] or 0
        worst = max(plain["messages_lost"].items(), key=lambda item: item[1]["lost"],
                    default=(None, {"lost": 0}))
        check("none", "every loop topic at its rate (<= 2 % of samples missing)",
              bool(rates) and expected > 0 and worst[1]["lost"] <= RATE_TOLERANCE * expected,
              f"most missing: {worst[0]} {worst[1]['lost']} of {expected}; rates "
              f"{min(rates.values(), default=0):.1f}-{max(rates.values(), default=0):.1f} Hz")
        difference = plain["fidelity"]["period_relative_difference"]
        check("none", "decay period within 3 % of the twin's",
              difference is not None and abs(difference) <= PERIOD_TOLERANCE,
              "no decay" if difference is None else f"{difference * 100:+.2f} %")
    for name, rise in delay_rises(ran, conditions).items():
        added, hop_rise = rise["added_ms"], rise["hop_rise_ms"]
        check(name, f"the latency rises by {added:g} +- {DELAY_RISE_TOLERANCE * 1e3:g} ms on "
                    f"the {rise['hop']} hop (across the {rise['link']} host's link)",
              hop_rise is not None
              and abs(hop_rise - added) <= DELAY_RISE_TOLERANCE * 1e3,
              f"{rise['hop']} hop {_format(hop_rise)} over {rise['baseline']}; end to end "
              f"(reported: it carries every hop's CPU contention) at the drive "
              f"{_format(rise['end_to_end_at_drive_rise_ms'])}, recorded "
              f"{_format(rise['end_to_end_recorded_rise_ms'])}, at the drive over the kernel "
              f"bridge {_format(rise['end_to_end_at_drive_over_bridge_ms'])}; other hops "
              + ", ".join(f"{message} {_format(value)}"
                          for message, value in rise["other_hops_rise_ms"].items()))
        entry = ran[name]
        horizon = (entry.get("delay_compensation_horizon") or {}).get("median_s")
        at_drive, horizon_rise = rise["end_to_end_at_drive_rise_ms"], rise["horizon_rise_ms"]
        difference = entry["fidelity"]["period_relative_difference"]
        # One-sided: a horizon short of the delay is the failure to follow; one longer than
        # the rise at the drive is reported (a load spike on one 2-core machine took the
        # median age up 21 ms against 11 ms at the drive once, the period still +0.15 %).
        check(name, "the delay compensation's horizon follows the stamps (its rise at least "
                    f"the rise at the drive less {DELAY_RISE_TOLERANCE * 1e3:g} ms), reported "
                    "with the period against the twin's",
              horizon_rise is not None and at_drive is not None and difference is not None
              and horizon_rise >= at_drive - DELAY_RISE_TOLERANCE * 1e3,
              f"horizon {'n/a' if horizon is None else f'{horizon * 1e3:.1f} ms'} "
              f"({_format(horizon_rise)} over {rise['baseline']}; at the drive "
              f"{_format(at_drive)}), period "
              f"{'n/a' if difference is None else f'{difference * 100:+.2f} %'} against the "
              f"twin's")
    for name, entry in ran.items():
        cut = entry.get("cut")
        if cut is None:
            continue

        def times(key):
            return ", ".join("n/a" if w.get(key) is None else f"{w[key]:.3f}"
                             for w in cut["winches"].values())
        check(name, "every winch at safe pretension within the stale timeout",
              cut["all_safe_within_timeout"],
              f"safe commands {times('to_safe_s')} s after the cut (timeout "
              f"{cut['stale_timeout_s']} s); measured force within 0.5 N of "
              f"{cut['safe_pretension']} N after {times('at_safe_pretension_s')} s")
        bounds = [value["within_bounds"] for value in cut["forces"].values()]
        check(name, "forces never leave [f_min, f_max]",
              bool(bounds) and all(bounds) and all(
                  f["within_bounds"] for f in (entry.get("forces") or {}).values()),
              ", ".join(f"{label} {value['min']:.2f}..{value['max']:.2f} N"
                        for label, value in cut["forces"].items()))
        check(name, "the loop recovers by itself when the link returns", cut["all_recovered"],
              f"normal commands again {_format(cut['recovered_s_max'], ' s')} after the link "
              f"returned (w_I {_format(cut['numerical_load_resumed_s'], ' s')} after), no "
              f"safe command for {cut['recovery_hold_s']:g} s after; later safe commands "
              f"(another cause, reported): {cut['later_safe_commands']}")
        check(name, "the bag holds the whole episode", cut["bag_holds_episode"],
              "largest gap between winch states " + (
                  "n/a" if cut["largest_state_gap_s"] is None
                  else f"{cut['largest_state_gap_s']:.3f} s"))
    return results


def _interrupt(signum, _frame) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


def _run_one(plan: HostsPlan, condition: Condition, args: argparse.Namespace
             ) -> dict[str, Any]:
    """One condition into ``<out>/<name>``: its figures, or its error (the next condition
    still runs; the checks fail on it)."""
    folder = args.out / condition.name
    print(f"reathm-demo-hosts: condition '{condition.name}': {condition.mechanism}",
          flush=True)
    try:
        facts = run_condition(plan, condition, folder, args.domain_id, args.params_file)
        summary = write_report(folder / "bag", folder / "report")
        for line in headline(summary):
            print(f"  {line}")
        return condition_figures(condition, facts, summary, folder / "bag")
    except Exception as error:    # noqa: BLE001 - reported as the condition's failure
        text = f"{type(error).__name__}: {error}"
        print(f"reathm-demo-hosts: condition '{condition.name}' failed: {text}",
              file=sys.stderr)
        return {"description": condition.description, "mechanism": condition.mechanism,
                "error": text}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="reathm-demo-hosts", description=__doc__.splitlines()[0])
    parser.add_argument("hosts", type=Path, help="hosts file (config/hosts/*.yaml)")
    parser.add_argument("--out", type=Path, required=True, help="run folder (replaced)")
    parser.add_argument("--conditions", help="comma-separated names instead of the file's")
    parser.add_argument("--domain-id", type=int,
                        default=int(os.environ.get("ROS_DOMAIN_ID", "41")))
    parser.add_argument("--params-file", action="append", default=[], type=Path,
                        help="one more parameter file for every node (e.g. a shorter decay)")
    args = parser.parse_args(argv)
    try:
        plan = load_plan(args.hosts)
        conditions = plan.conditions
        if args.conditions:
            names = [name.strip() for name in args.conditions.split(",") if name.strip()]
            missing = [name for name in names if name not in plan.available]
            if missing:
                raise ParameterError("--conditions", f"unknown {missing}; the file has "
                                                     f"{sorted(plan.available)}")
            conditions = tuple(plan.available[name] for name in names)
    except ParameterError as error:
        print(f"reathm-demo-hosts: configuration error: {error}", file=sys.stderr)
        return 2
    reason = unavailable_reason()
    if reason is not None:
        print(f"reathm-demo-hosts: cannot make the lab's hosts here: {reason}", file=sys.stderr)
        return 2
    # SIGTERM and SIGHUP as Ctrl-C: the hosts' context removes them on the way out.
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    if args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True)
    figures: dict[str, Any] = {}
    try:
        for condition in conditions:
            figures[condition.name] = _run_one(plan, condition, args)
    except KeyboardInterrupt:     # Ctrl-C or SIGTERM: the hosts are removed already
        print("reathm-demo-hosts: interrupted; the hosts were removed", file=sys.stderr)
        return 130
    results = checks(figures, {condition.name: condition for condition in conditions})
    document = {"graph": str(plan.graph), "domain_id": args.domain_id,
                "clock": "one machine: every namespace reads the same kernel clock, so "
                         "stamps compare exactly; on a lab the computers' clocks must be "
                         "synchronised (chrony or PTP) and every cross-computer age is off by "
                         "their offset",
                "conditions": figures,
                "delay_rises": delay_rises(
                    {name: entry for name, entry in figures.items() if "error" not in entry},
                    {condition.name: condition for condition in conditions}),
                "checks": results}
    with StagedOutputs() as outputs:
        outputs.write_text(args.out / "summary.json",
                           json.dumps(document, indent=2, sort_keys=True))
    print("\nreathm-demo-hosts: checks")
    for result in results:
        print(f"  [{'ok' if result['ok'] else 'FAILED'}] {result['condition']}: "
              f"{result['check']}: {result['figure']}")
    print(f"  summary: {args.out / 'summary.json'}")
    return 0 if all(result["ok"] for result in results) else 1


if __name__ == "__main__":
    sys.exit(main())
