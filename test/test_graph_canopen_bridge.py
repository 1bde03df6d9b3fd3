"""The canopen_bridge node over DDS (loopback, own domain) with its drives emulated in-process on
python-can's virtual bus (reathm_sim's emulated_canopen_bridge): bring-up, WinchState at the SYNC
rate, commands reaching the drives, stale commands -> safe pretension on /diagnostics, ~/halt ->
QUICK STOP ACTIVE, ~/recover -> OPERATION ENABLED, ~/init errors naming drive and step, bad
parameters. (Drive faults, lost heartbeats and bus errors are covered against the core in
test_canopen_bridge.py.) Every wait is on messages, with a timeout."""
from __future__ import annotations

import copy
import subprocess
import uuid

import pytest
from conftest import lease_domain, require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from std_srvs.srv import Trigger

from reathm_common.ros import LOOP_QOS, stamp_to_seconds
from reathm_msgs.msg import WinchCommand, WinchState

from conftest import REPO, write_parameter_file
from graph_support import DdsProbe, log_tail, start_node, stop

pytestmark = pytest.mark.ros

DOMAIN_ID = lease_domain()
NAMES = ("winch_1", "winch_2")
DRUM = {"winch_1": 0.3, "winch_2": -0.2}       # rad, fixed drums (J-3 configuration 1)
STIFFNESS = 8.0                                 # N/rad, rig.winch_*.spring_stiffness
SAFE_PRETENSION = 4.0                           # N, rig.safe_pretension
RIG = REPO / "config/rigs/one_dof_rig.yaml"


def can_parameters(emulate: bool = True, **overrides) -> dict:
    winch = {"eds": "package://reathm_winch_driver/eds/winch_drive.eds",
             "position_scale": 5.992112452678286e-06,
             "drum_angle": {"index": 0x2100, "subindex": 0, "scale": 0.00038349519697141029},
             "force": {"index": 0x2110, "subindex": 0, "scale": 0.001}}
    # feedback_timeout: the drives are emulated in the bridge's own process, so a stall of
    # that process on a loaded 2-core CI machine (0.15-0.8 s seen) ages their TPDOs too; the
    # stale-feedback fault has its own tests (test_faults_canopen.py).
    can = {"interface": "virtual", "channel": f"node-test-{uuid.uuid4().hex}",
           "emulate_drives": emulate, "sync_period": 0.005, "feedback_timeout": 1.0,
           "command_timeout": 0.1, "winches": list(NAMES),
           "emulation": {"servo_delay": 0.015, "winch_1": {"drum_angle": DRUM["winch_1"]},
                         "winch_2": {"drum_angle": DRUM["winch_2"]}}}
    if not emulate:   # the driver's own node knows no emulation keys (they would be refused)
        del can["emulation"]
    for node_id, name in enumerate(NAMES, start=1):
        can[name] = dict(copy.deepcopy(winch), node_id=node_id)
    can.update(overrides)
    for name in set(NAMES) - set(can["winches"]):   # a winch off this bus has no keys here
        del can[name]
    return {"can": can}


class BridgeProbe(DdsProbe):
    def __init__(self):
        super().__init__(DOMAIN_ID)
        self.states = {name: [] for name in NAMES}
        self.diagnostics = []
        for name in NAMES:
            self.node.create_subscription(WinchState, f"/reathm/winch/{name}/state",
                                          lambda m, n=name: self.states[n].append(m), LOOP_QOS)
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics",
            lambda m: self.diagnostics.extend(s for s in m.status
                                              if s.name.startswith("canopen_bridge")),
            100)
        self.commands = {name: self.node.create_publisher(WinchCommand,
                                                          f"/reathm/winch/{name}/command",
                                                          LOOP_QOS) for name in NAMES}

    def latest(self, name: str) -> WinchState | None:
        return self.states[name][-1] if self.states[name] else None

    def call(self, service: str) -> Trigger.Response:
        client = self.node.create_client(Trigger, f"/reathm/canopen_bridge/{service}")
        self.spin_until(client.service_is_ready, 20.0, f"service ~/{service}")
        future = client.call_async(Trigger.Request())
        self.spin_until(future.done, 20.0, f"the response of ~/{service}")
        return future.result()

    def said(self, *words: str) -> bool:
        return any(all(word in status.message for word in words) for status in self.diagnostics)


def start_bridge(tmp_path, parameters: dict):
    """The bridge node; with emulated drives, reathm_sim's emulated_canopen_bridge (the same
    node with the drives in its process), else the driver package's own."""
    files = [RIG, write_parameter_file(tmp_path / "can.yaml", parameters)]
    log = tmp_path / "canopen_bridge.log"
    package, executable = (("reathm_sim", "emulated_canopen_bridge")
                           if parameters["can"]["emulate_drives"]
                           else ("reathm_winch_driver", "canopen_bridge"))
    return start_node(package, executable, files, DOMAIN_ID, log), log


def alive(process: subprocess.Popen, log) -> None:
    if process.poll() is not None:
        raise AssertionError(f"canopen_bridge exited with {process.returncode}:\n{log_tail(log)}")


def test_bridge_node_streams_states_follows_commands_halts_and_recovers(tmp_path):
    process, log = start_bridge(tmp_path, can_parameters())
    probe = BridgeProbe()
    try:
        probe.spin_until(lambda: all(len(probe.states[n]) >= 400 for n in NAMES), 30.0,
                         "400 winch states of each drive", during=lambda: alive(process, log))
        for name in NAMES:
            recent = probe.states[name][-200:]   # past the bring-up
            stamps = [stamp_to_seconds(m.header.stamp) for m in recent]
            assert all(b > a for a, b in zip(stamps, stamps[1:])), "stamps must increase"
            rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
            assert 160.0 < rate < 240.0, f"{name}: {rate:.0f} Hz, expected the 200 Hz SYNC"
            errors = [status.message for status in probe.diagnostics
                      if status.level == DiagnosticStatus.ERROR]
            assert recent[-1].drive_state == "OPERATION ENABLED" and not recent[-1].fault, \
                f"{name}: {recent[-1].drive_state}, fault {recent[-1].fault}; errors {errors}"
            assert recent[-1].drum_angle == pytest.approx(DRUM[name], abs=4e-4)
            assert recent[-1].drum_velocity == pytest.approx(0.0, abs=1e-6)
            assert recent[-1].header.frame_id == name
        # No command yet: safe pretension, J-3 eq. (7) with f_c = rig.safe_pretension.
        probe.spin_until(lambda: all(abs(probe.latest(n).force - SAFE_PRETENSION) < 0.01
                                     for n in NAMES), 5.0, "safe pretension on both drives")

        # Commands reach the drives: theta_c = theta_w + 8 N / k_theta_r gives 8 N.
        targets = {name: DRUM[name] + 8.0 / STIFFNESS for name in NAMES}

        def command() -> None:
            for name, angle in targets.items():
                probe.commands[name].publish(WinchCommand(shaft_angle=angle, target_force=8.0))

        probe.spin_until(lambda: all(abs(probe.latest(n).force - 8.0) < 0.01
                                     and abs(probe.latest(n).shaft_angle - targets[n]) < 1e-4
                                     for n in NAMES), 5.0, "8 N on both drives", during=command)
        probe.spin_until(lambda: probe.said("following commands on every winch"), 5.0,
                         "the bridge reporting it follows the commands")

        # Commands stop: stale after can.command_timeout -> safe pretension, on /diagnostics.
        probe.spin_until(lambda: all(abs(probe.latest(n).force - SAFE_PRETENSION) < 0.01
                                     for n in NAMES), 5.0,
                         "safe pretension after the commands stop")
        probe.spin_until(lambda: probe.said("stale command", "safe pretension"), 5.0,
                         "the stale-command diagnostic")

        response = probe.call("halt")
        assert response.success, response.message
        probe.spin_until(lambda: all(probe.latest(n).drive_state == "QUICK STOP ACTIVE"
                                     for n in NAMES), 5.0, "QUICK STOP ACTIVE in WinchState")
        probe.spin_until(lambda: probe.said("halted"), 5.0, "the halt on /diagnostics")
        response = probe.call("recover")
        assert response.success, response.message
        probe.spin_until(lambda: all(probe.latest(n).drive_state == "OPERATION ENABLED"
                                     for n in NAMES), 5.0, "OPERATION ENABLED after ~/recover")
        response = probe.call("init")
        assert not response.success and "already running" in response.message
    finally:
        probe.close()
        stop(process)
    assert process.returncode == 0, log_tail(log)


def test_bring_up_failure_names_the_drive_and_the_step(tmp_path):
    # No drive answers on this bus (nothing emulated): the node stays up and says why.
    process, log = start_bridge(tmp_path, can_parameters(emulate=False, sdo_timeout=0.1,
                                                         winches=["winch_1"]))
    probe = BridgeProbe()
    try:
        probe.spin_until(lambda: probe.said("bring-up failed", "winch_1 (node 1)", "device type"),
                         30.0, "the bring-up failure on /diagnostics",
                         during=lambda: alive(process, log))
        assert any(s.level == bytes([2]) for s in probe.diagnostics)
        response = probe.call("init")
        assert not response.success
        assert "winch_1 (node 1)" in response.message and "bring-up step" in response.message
        assert "device type" in response.message
    finally:
        probe.close()
        stop(process)
    assert process.returncode == 0, log_tail(log)


def test_emulation_on_a_real_interface_is_a_configuration_error(tmp_path):
    process, log = start_bridge(tmp_path, can_parameters(interface="socketcan"))
    try:
        assert process.wait(60) == 2
    except subprocess.TimeoutExpired:
        stop(process)
        raise
    assert "can.emulate_drives" in log.read_text()


def test_the_production_bridge_refuses_emulated_drives(tmp_path):
    """The driver package's node drives hardware only: emulation is the simulator's node."""
    files = [RIG, write_parameter_file(tmp_path / "can.yaml", can_parameters())]
    log = tmp_path / "canopen_bridge.log"
    process = start_node("reathm_winch_driver", "canopen_bridge", files, DOMAIN_ID, log)
    try:
        assert process.wait(60) == 2
    except subprocess.TimeoutExpired:
        stop(process)
        raise
    text = log.read_text()
    assert "can.emulate_drives" in text and "emulated_canopen_bridge" in text
