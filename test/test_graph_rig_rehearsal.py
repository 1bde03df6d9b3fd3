"""The rig rehearsal over DDS (issue 12, item 5): config/graphs/barge_rig_rehearsal.yaml as
``make demo-rig`` runs it (the production qtm_client and canopen_bridge on the rig emulator's
QTM RT server and CiA 402 drives, composed as the graph file says, loopback only, the test's
own domain and ports), while the test plays the lab's failures through the rig emulator's
fault-injection services:

* the loop closes: every winch follows commands (no safe mode) while the platform decays;
* the QTM link goes down: the winch controllers hold safe pretension within f_c's stale
  timeout (the numerical substructure has no pose to answer); the link comes back: the QTM
  client reconnects by itself and the winches follow commands again;
* a drive's CAN link is cut: the bridge reports the lost drive, holds every winch at safe
  pretension and keeps the fault latched after the link is back (until ~/recover);
* the true cable forces stay within [f_min, f_max] throughout.

Every wait is on messages, with a timeout. The rehearsal takes nearly all of this 2-core VM
(README, "The rig rehearsal"), whose speed halves for minutes at a time: a loop that closed
but could not hold its timing (the controllers' safe pretension for stale inputs only) is
reported as XFAIL with the reasons and the interpreter's speed, as test_graph_transports
reports a DDS run that missed its timing; any other reason, or a loop that never closed,
fails."""
from __future__ import annotations

import socket
import subprocess
import time
import timeit

import pytest
from conftest import REPO, require_ros, write_parameter_file

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from diagnostic_msgs.msg import DiagnosticArray
from std_srvs.srv import SetBool

from reathm_bringup.launch import resolve_executable
from reathm_common.ros import LOOP_QOS
from reathm_msgs.msg import CableForces, WinchCommand

from graph_support import DdsProbe, log_tail, stop

pytestmark = pytest.mark.ros

GRAPH = REPO / "config/graphs/barge_rig_rehearsal.yaml"
WINCHES = ("winch_1", "winch_2", "winch_3", "winch_4")
FORCE_MIN, FORCE_MAX = 1.0, 50.0            # N, rig.force_min / force_max
TARGET_TIMEOUT = 0.5                        # s, winch_controller.safety.target_timeout
ERROR = 2
#: The winch controllers' safe-pretension reasons that say the loop's timing was not kept (an
#: input too old, the recovery time after one) ...
TIMING_REASONS = ("stale", "recovering")
#: ... and those of a loop not started yet, taken as timing only before it first closed (a
#: non-finite f_c after that would be a fault).
START_REASONS = ("until winch state and f_c arrive", "no winch state yet",
                 "non-finite target force")


def _only(message: str, reasons: tuple[str, ...]) -> bool:
    """Every reason a controller gave ("safe pretension: A; B") is one of ``reasons``."""
    given = message.removeprefix("safe pretension:").split(";")
    return all(any(reason in part for reason in reasons) for part in given)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_rehearsal_closes_the_loop_and_rides_out_a_lost_qtm_and_a_cut_drive(tmp_path,
                                                                           domain_id):
    overrides = write_parameter_file(tmp_path / "rehearsal.yaml", {
        "experiment": {"duration": 120.0},      # ended by the test
        "qtm": {"port": free_port()},
        "can": {"socketcand": {"port": free_port()}}})
    launch = subprocess.Popen(
        [resolve_executable("reathm_bringup", "reathm-launch"), str(GRAPH), "--all",
         "--domain-id", str(domain_id), "--params-file", str(overrides),
         "--log-dir", str(tmp_path / "logs")],
        stdout=(tmp_path / "launch.log").open("wb"), stderr=subprocess.STDOUT)
    probe = DdsProbe(domain_id)
    try:
        node = probe.node
        latest: dict[str, WinchCommand] = {}
        forces: list[float] = []
        bridge_errors: list[str] = []
        bus_values: dict[str, str] = {}
        controller_reasons: set[str] = set()
        start_reasons: set[str] = set()       # those seen before the loop first closed
        closed_once = [False]
        ever_closed = [False]
        for name in WINCHES:
            node.create_subscription(WinchCommand, f"/reathm/winch/{name}/command",
                                     lambda m, n=name: latest.__setitem__(n, m), LOOP_QOS)
        node.create_subscription(CableForces, "/reathm/sim/cable_forces",
                                 lambda m: forces.extend(m.forces), LOOP_QOS)

        def on_diagnostics(message: DiagnosticArray) -> None:
            for status in message.status:
                level = status.level[0] if isinstance(status.level, bytes) else status.level
                if status.name.startswith("canopen_bridge"):
                    if level == ERROR:
                        bridge_errors.append(f"{status.name}: {status.message}")
                    if "CAN bus" in status.name:
                        bus_values.update({v.key: v.value for v in status.values})
                elif (status.name.startswith("winch_controller")
                      and status.message.startswith("safe pretension")):
                    (controller_reasons if ever_closed[0] else start_reasons).add(
                        status.message)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 100)

        def all_following() -> bool:
            following = (len(latest) == len(WINCHES)
                         and not any(command.safe_mode for command in latest.values()))
            closed_once[0] = closed_once[0] or following
            ever_closed[0] = ever_closed[0] or following
            return following

        def all_safe() -> bool:
            return all(command.safe_mode for command in latest.values())

        def call(service: str, data: bool) -> None:
            client = node.create_client(SetBool, f"/reathm/rig_emulator/{service}")
            probe.spin_until(client.service_is_ready, 30, f"the service {service}")
            future = client.call_async(SetBool.Request(data=data))
            probe.spin_until(future.done, 10, f"the answer of {service}")
            assert future.result().success, future.result().message

        def follow_for(seconds: float, timeout: float, what: str) -> None:
            """Every winch following commands, without a break, for ``seconds``."""
            since = [None]

            def held() -> bool:
                if not all_following():
                    since[0] = None
                    return False
                since[0] = since[0] or time.monotonic()
                return time.monotonic() - since[0] >= seconds
            try:
                probe.spin_until(held, timeout, what)
            except AssertionError as error:
                timing_only = (all(_only(message, TIMING_REASONS)
                                   for message in controller_reasons)
                               and all(_only(message, TIMING_REASONS + START_REASONS)
                                       for message in start_reasons))
                if closed_once[0] and timing_only:
                    speed = min(timeit.repeat("sum(range(1000))", number=2000, repeat=3))
                    pytest.xfail(f"the rehearsal closed its loop but did not keep its timing "
                                 f"on this machine ({what}): the controllers held safe "
                                 f"pretension for {sorted(controller_reasons | start_reasons)}; "
                                 f"sum(range(1000)) {speed / 2000 * 1e6:.1f} us")
                raise AssertionError(f"{error}; the loop closed at least once: "
                                     f"{closed_once[0]}; the controllers' safe-pretension "
                                     f"reasons: {sorted(start_reasons)} before it first "
                                     f"closed, {sorted(controller_reasons)} after") from error

        follow_for(3.0, 90, "the loop closed: every winch following commands for 3 s")

        call("qtm_link", False)
        lost = time.monotonic()
        probe.spin_until(all_safe, 5, "safe pretension after the QTM link went down")
        assert time.monotonic() - lost <= TARGET_TIMEOUT + 0.5
        call("qtm_link", True)
        closed_once[0] = False        # an XFAIL below needs the loop closed after the reconnect
        follow_for(2.0, 30, "the loop closed again after QTM came back")

        # Only what the bridge reports after the cut counts (a stall of the machine at
        # start-up once had it report every drive, winch_2 among them, long before).
        errors_before_cut = len(bridge_errors)
        call("drive_link/winch_2", False)
        probe.spin_until(lambda: any("winch_2" in error
                                     for error in bridge_errors[errors_before_cut:]), 5,
                         "the bridge reporting the lost winch_2 drive")
        # The bridge holds every drive at safe pretension (the controllers of the other
        # winches still see their states and need not know).
        probe.spin_until(lambda: bus_values.get("following_commands") == "False", 5,
                         "the bridge holding every winch at safe pretension")
        call("drive_link/winch_2", True)
        probe.spin_until(lambda: "winch_2" in bus_values.get("latched_faults", ""), 5,
                         "the fault latched on the bus status")
        settled = time.monotonic()
        probe.spin_until(lambda: time.monotonic() - settled > 1.0, 5, "a second more")
        assert "winch_2" in bus_values.get("latched_faults", ""), bus_values
        assert bus_values.get("following_commands") == "False", bus_values
        assert launch.poll() is None, log_tail(tmp_path / "launch.log")
        assert forces and FORCE_MIN <= min(forces) and max(forces) <= FORCE_MAX, (
            min(forces), max(forces))
    finally:
        probe.close()
        stop(launch)
    logs = "\n".join(f"--- {path.name}\n{log_tail(path)}"
                     for path in sorted((tmp_path / "logs").glob("*.log")))
    assert launch.returncode == 0, log_tail(tmp_path / "launch.log") + logs
