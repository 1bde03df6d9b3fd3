"""CanopenBridge against emulated CiA 402 drives on python-can's virtual bus (in-process):
bring-up, 200 Hz streaming, a drive fault, a lost heartbeat, bus errors, bad configuration
and bad input. Every wait is on an event or condition with a timeout, never a sleep."""
from __future__ import annotations

import math
import threading
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import can
import pytest

from reathm_common.params import ParameterError, load_parameter_files
from reathm_sim.cia402_emulator import (
    WINCH_DRIVE_EDS,
    DeviceState,
    DriveMechanics,
    EmulatedDriveRack,
    InterruptibleBus,
)
from reathm_winch_driver.canopen_bridge import (
    BridgeError,
    BridgePhase,
    BringUpError,
    CanopenBridge,
    CommandError,
    DiagnosticLevel,
    bridge_config_from_params,
)
from reathm_winch_driver.canopen_bridge.config import resolve_eds_path

REPO = Path(__file__).resolve().parents[1]
NAMES = ("winch_1", "winch_2", "winch_3", "winch_4")
SAFE_PRETENSION = 10.0     # N
FORCE_MIN, FORCE_MAX = 1.0, 50.0   # N, rig.force_min / rig.force_max
STIFFNESS = 8.0            # N/rad, k_theta_r
SPRING_OFFSET = 0.05       # rad, theta_0
DRUM = {1: 0.10, 2: -0.20, 3: 0.30, 4: 0.05, 5: -0.5}   # rad, fixed drums (J-3 config. 1)
MECHANICS = DriveMechanics(spring_stiffness=STIFFNESS, spring_offset=SPRING_OFFSET)
WAIT = 3.0                 # s, upper bound of every wait on an event
# rad: the safe angle comes from the drum encoder reading, quantised to its resolution.
TOL = MECHANICS.drum_scale / 2 + 2 * MECHANICS.position_scale
pytestmark = pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning")


# Timeouts generous enough for a loaded 2-core machine (threads of 4 drives + the bridge share
# one GIL), short enough that the tests stay quick.
HEARTBEAT_TIMEOUT = 0.6


def rig_params(cables=NAMES, safe_pretension=SAFE_PRETENSION, force_min=FORCE_MIN,
               force_max=FORCE_MAX, spring_stiffness=STIFFNESS,
               spring_offset=SPRING_OFFSET) -> dict:
    """The rig keys the bridge reads through reathm_common.rig.rig_from_params: a rig of these
    cables (geometry of no concern to the bridge) with the bounds and clocksprings above."""
    params = {
        "rig.name": "bridge_test_rig", "rig.cable_names": list(cables),
        "rig.controlled_dofs": ["x"],
        "rig.safe_pretension": safe_pretension,
        "rig.force_min": force_min, "rig.force_max": force_max,
    }
    for index, name in enumerate(cables):
        params.update({
            f"rig.{name}.exit_point": [float(index), 0.0, 0.0],
            f"rig.{name}.anchor": [0.0, 0.0, 0.0],
            f"rig.{name}.drum_radius": 0.06,
            f"rig.{name}.spring_stiffness": spring_stiffness,
            f"rig.{name}.spring_offset": spring_offset,
        })
    return params


def bridge_params(names=NAMES, **overrides) -> dict:
    params = {
        "can.interface": "virtual", "can.channel": "unused", "can.winches": list(names),
        "can.sync_period": 0.005, "can.heartbeat_period": 0.1,
        "can.heartbeat_timeout": HEARTBEAT_TIMEOUT,
        "can.master_heartbeat_period": 0.05, "can.drive_heartbeat_timeout": 0.6,
        "can.transition_timeout": 1.0, "can.feedback_timeout": 0.5,
        "can.command_timeout": 0.5, "can.safe_ramp_speed": 5.0,
        **rig_params(),
    }
    for node_id, name in enumerate(names, start=1):
        params.update({
            f"can.{name}.node_id": node_id,
            f"can.{name}.eds": str(WINCH_DRIVE_EDS),
            f"can.{name}.position_scale": MECHANICS.position_scale,
            f"can.{name}.drum_angle.index": 0x2100,
            f"can.{name}.drum_angle.scale": MECHANICS.drum_scale,
            f"can.{name}.force.index": 0x2110,
            f"can.{name}.force.scale": MECHANICS.force_scale,
        })
    params.update(overrides)
    return params


def safe_angle(node_id: int) -> float:
    """J-3 eq. (7) with the safe pretension: theta_w + f_safe / k_theta_r + theta_0."""
    return DRUM[node_id] + SAFE_PRETENSION / STIFFNESS + SPRING_OFFSET


@dataclass
class Rig:
    rack: EmulatedDriveRack
    bus: can.BusABC
    bridge: CanopenBridge
    stop_stream: threading.Event = field(default_factory=threading.Event)   # see stream()

    def drive(self, node_id: int):
        return self.rack[node_id]

    def wait(self, predicate: Callable[[], bool], timeout: float = WAIT) -> bool:
        return self.bridge.wait_until(predicate, timeout)

    def has_event(self, level: DiagnosticLevel, winch: str | None, *words: str) -> bool:
        return any(event.level == level and event.winch == winch
                   and all(word in event.message for word in words)
                   for event in self.bridge.diagnostics)


@pytest.fixture()
def make_rig():
    made: list[Rig] = []

    def make(node_ids=(1, 2, 3, 4), params=None, wrap_bus=None, start=True,
             history=0) -> Rig:
        channel = f"bridge-{uuid.uuid4().hex}"
        rack = EmulatedDriveRack.on_virtual_channel(
            channel, node_ids, mechanics=MECHANICS, drum_angles=DRUM, record_history=history)
        bus = can.Bus(interface="virtual", channel=channel)
        if wrap_bus is not None:
            bus = wrap_bus(bus)
        try:
            bridge = CanopenBridge(bus, params if params is not None else bridge_params())
        except Exception:
            rack.close()
            bus.shutdown()
            raise
        rig = Rig(rack, bus, bridge)
        made.append(rig)
        if start:
            bridge.start()
        return rig

    yield make
    for rig in made:
        rig.bridge.stop()
        rig.rack.close()
        rig.bus.shutdown()


def stream(rig: Rig, angle: Callable[[int, str], float]) -> list[dict[str, float]]:
    """Command every winch from the cycle thread: the command given after cycle k is sent with
    cycle k+1. Returns the list of commands, in the order given."""
    given: list[dict[str, float]] = []

    def on_cycle(index: int) -> None:
        if rig.stop_stream.is_set():
            return
        command = {name: angle(len(given), name) for name in rig.bridge.winch_names}
        given.append(command)
        rig.bridge.command(command)

    rig.bridge.add_cycle_callback(on_cycle)
    return given


# ====================================================================== configuration
def test_example_parameter_file_with_the_rig_file_is_valid():
    params = load_parameter_files([REPO / "config/rigs/barge_configuration_2.yaml",
                                   REPO / "config/can/winch_drives.yaml"])
    config = bridge_config_from_params(params)
    assert config.winch_names == NAMES
    assert [winch.node_id for winch in config.winches] == [1, 2, 3, 4]
    assert config.winches[0].eds_path.resolve() == WINCH_DRIVE_EDS
    assert config.winches[2].safe_shaft_angle(0.5) == pytest.approx(0.5 + 10.0 / 8.0)


def _fake_ament_index(monkeypatch, shares: dict[str, Path]) -> None:
    """An ament_index_python whose index holds ``shares`` (package -> share directory)."""
    import sys
    import types

    class PackageNotFoundError(KeyError):
        pass

    def get_package_share_directory(package: str) -> str:
        if package not in shares:
            raise PackageNotFoundError(package)
        return str(shares[package])

    packages = types.ModuleType("ament_index_python.packages")
    packages.PackageNotFoundError = PackageNotFoundError
    packages.get_package_share_directory = get_package_share_directory
    root = types.ModuleType("ament_index_python")
    root.packages = packages
    monkeypatch.setitem(sys.modules, "ament_index_python", root)
    monkeypatch.setitem(sys.modules, "ament_index_python.packages", packages)


def test_package_urls_resolve_through_the_ament_index_with_the_venv_fallback(
        tmp_path, monkeypatch):
    import importlib.util
    url = "package://reathm_winch_driver/eds/winch_drive.eds"
    folder = importlib.util.find_spec("reathm_winch_driver").submodule_search_locations[0]
    source = (Path(folder) / "eds" / "winch_drive.eds").resolve()
    assert source.is_file()
    # The package in no ament index (a venv): the Python package's folder (the source tree
    # of an editable install).
    _fake_ament_index(monkeypatch, {})
    assert resolve_eds_path(url, "can.winch_1.eds").resolve() == source
    # An install: the package's share/ directory, where setup.py puts the EDS.
    share = tmp_path / "share" / "reathm_winch_driver"
    (share / "eds").mkdir(parents=True)
    (share / "eds" / "winch_drive.eds").write_text(source.read_text())
    _fake_ament_index(monkeypatch, {"reathm_winch_driver": share})
    assert resolve_eds_path(url, "can.winch_1.eds") == share / "eds" / "winch_drive.eds"
    # Not in share/ (or the package not in the index): the Python package's folder again.
    (share / "eds" / "winch_drive.eds").unlink()
    assert resolve_eds_path(url, "can.winch_1.eds").resolve() == source
    with pytest.raises(ParameterError, match="reathm_nowhere") as error:
        resolve_eds_path("package://reathm_nowhere/x.eds", "can.winch_2.eds")
    assert error.value.key == "can.winch_2.eds"


def test_the_drive_eds_is_installed_to_the_driver_package_share():
    import ast
    setup = (REPO / "src/reathm_winch_driver/setup.py").read_text()
    data_files = next(node.value for node in ast.walk(ast.parse(setup))
                      if isinstance(node, ast.keyword) and node.arg == "data_files")
    installed = {}
    for entry in data_files.elts:
        target = entry.elts[0]
        where = (target.left.left.value + "reathm_winch_driver" + target.right.value
                 if isinstance(target, ast.BinOp) and isinstance(target.left, ast.BinOp)
                 else None)
        if where is not None:
            installed[where] = [item.value for item in entry.elts[1].elts]
    assert installed.get("share/reathm_winch_driver/eds") == [
        "reathm_winch_driver/eds/winch_drive.eds"]
    assert (REPO / "src/reathm_winch_driver/reathm_winch_driver/eds/winch_drive.eds").is_file()
    # Every configuration takes the EDS from the driver package, none from the simulator.
    for path in sorted((REPO / "config/can").glob("*.yaml")):
        text = path.read_text()
        assert "package://reathm_sim" not in text, path.name
        assert "package://reathm_winch_driver/eds/winch_drive.eds" in text, path.name


def test_the_node_id_of_a_drive_has_one_key():
    params = bridge_params(**{"rig.winch_2.can_node_id": 2})
    with pytest.raises(ParameterError, match="can.winch_2.node_id") as error:
        bridge_config_from_params(params)
    assert error.value.key == "rig.winch_2.can_node_id"
    del params["rig.winch_2.can_node_id"], params["can.winch_2.node_id"]
    with pytest.raises(ParameterError) as missing:
        bridge_config_from_params(params)
    assert missing.value.key == "can.winch_2.node_id"
    for rig_file in sorted((REPO / "config/rigs").glob("*.yaml")):
        assert "can_node_id" not in rig_file.read_text(), rig_file.name


def test_the_bridge_reads_the_rig_through_rig_from_params():
    params = bridge_params()
    del params["rig.winch_3.drum_radius"]     # no concern of the bridge, but the rig's check
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(params)
    assert error.value.key == "rig.winch_3.drum_radius"
    params = bridge_params(**{"can.winch_2.spring_stiffness": 9.0,
                              "can.winch_2.spring_offset": -0.1})
    config = bridge_config_from_params(params)
    assert (config.winch("winch_2").spring_stiffness,
            config.winch("winch_2").spring_offset) == (9.0, -0.1)
    assert (config.winch("winch_1").spring_stiffness,
            config.winch("winch_1").spring_offset) == (STIFFNESS, SPRING_OFFSET)


def test_wrong_eds_path_names_the_key_and_the_path():
    params = bridge_params(**{"can.winch_3.eds": "/nonexistent/drive.eds"})
    with pytest.raises(ParameterError, match="/nonexistent/drive.eds") as error:
        bridge_config_from_params(params)
    assert error.value.key == "can.winch_3.eds"
    assert "not found" in str(error.value)


def test_unreadable_eds_is_a_clear_error(tmp_path):
    garbage = tmp_path / "garbage.eds"
    garbage.write_text("this is not an EDS\n[1000\n")
    with pytest.raises(ParameterError, match="cannot read EDS") as error:
        bridge_config_from_params(bridge_params(**{"can.winch_1.eds": str(garbage)}))
    assert error.value.key == "can.winch_1.eds"


def test_unknown_object_names_the_winch_node_and_object():
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(bridge_params(**{"can.winch_2.force.index": 0x2999}))
    assert error.value.key == "can.winch_2.force.index"
    assert "0x2999:00" in str(error.value) and "node 2" in str(error.value)
    assert "winch_2" in str(error.value)
    with pytest.raises(ParameterError) as sub_error:
        bridge_config_from_params(bridge_params(**{"can.winch_1.drum_angle.subindex": 3}))
    assert sub_error.value.key == "can.winch_1.drum_angle.subindex"
    with pytest.raises(ParameterError, match="PDO-mappable"):
        bridge_config_from_params(bridge_params(**{"can.winch_4.force.index": 0x6065}))


@pytest.mark.parametrize("key, value, named", [
    ("can.heartbeat_timeout", 0.05, "can.heartbeat_timeout"),
    ("can.heartbeat_period", 0.0105, "can.heartbeat_period"),
    ("can.winch_2.node_id", 1, "can.winch_2.node_id"),
    ("can.winch_1.position_scale", 0.0, "can.winch_1.position_scale"),
    ("can.master_node_id", 3, "can.master_node_id"),
    ("can.sync_period", math.nan, "can.sync_period"),
])
def test_bad_values_name_their_key(key, value, named):
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(bridge_params(**{key: value}))
    assert error.value.key == named


def test_missing_safe_pretension_names_the_rig_key():
    params = bridge_params()
    del params["rig.safe_pretension"]
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(params)
    assert error.value.key == "rig.safe_pretension"


def test_eds_missing_a_cia402_object_is_refused(tmp_path):
    text = WINCH_DRIVE_EDS.read_text().replace("[607A]", "[607B]")
    eds = tmp_path / "no_target.eds"
    eds.write_text(text)
    with pytest.raises(ParameterError, match="0x607A target position") as error:
        bridge_config_from_params(bridge_params(**{"can.winch_1.eds": str(eds)}))
    assert error.value.key == "can.winch_1.eds"


# ====================================================================== bring-up
def test_bring_up_four_drives_to_operation_enabled_and_safe_pretension(make_rig):
    rig = make_rig()
    bridge = rig.bridge
    assert bridge.phase is BridgePhase.RUNNING
    for node_id, name in enumerate(NAMES, start=1):
        drive = rig.drive(node_id)
        assert drive.state is DeviceState.OPERATION_ENABLED
        assert drive.nmt_state == "OPERATIONAL"
        assert drive.node.sdo[0x6061].raw == 8               # cyclic synchronous position
        assert drive.node.sdo[0x1017].raw == 100             # heartbeat producer, ms
        assert drive.node.sdo[0x1016][1].raw == (127 << 16) | 600
        assert drive.delay_cycles == 3                       # 0x1006 = 5000 us written
    states = bridge.states()
    assert all(state.cia402_state == "OPERATION ENABLED" and state.nmt_state == "OPERATIONAL"
               for state in states.values())
    # Until a command arrives, every cable is held at safe pretension (J-3 eq. 7).
    assert rig.wait(lambda: all(abs(rig.drive(i).shaft_angle - safe_angle(i)) < TOL
                                for i in (1, 2, 3, 4)))
    assert rig.wait(lambda: all(abs(s.force - SAFE_PRETENSION) < 0.01
                                for s in bridge.states().values()))
    states = bridge.states()
    for node_id, name in enumerate(NAMES, start=1):
        assert states[name].drum_angle == pytest.approx(DRUM[node_id], abs=MECHANICS.drum_scale)
        assert states[name].safe_pretension and not states[name].faulted
    assert rig.has_event(DiagnosticLevel.OK, None, "4 drives OPERATION ENABLED")
    assert not any(event.level >= DiagnosticLevel.ERROR for event in bridge.diagnostics)


def test_drive_that_never_reaches_operation_enabled_names_drive_and_step(make_rig):
    rig = make_rig(start=False)
    rig.drive(3).safe_torque_off = True
    with pytest.raises(BringUpError) as error:
        rig.bridge.start()
    assert error.value.winch == "winch_3" and error.value.node_id == 3
    assert error.value.step == "enable operation"
    assert "SWITCHED ON" in str(error.value) and "OPERATION ENABLED" in str(error.value)
    assert rig.bridge.phase is BridgePhase.STOPPED
    assert rig.has_event(DiagnosticLevel.ERROR, "winch_3", "enable operation")
    # The drives it had enabled are shut down again, not left running without SYNC.
    assert rig.drive(1).state is DeviceState.READY_TO_SWITCH_ON
    assert rig.drive(2).state is DeviceState.READY_TO_SWITCH_ON
    # Once the cause is gone, the same bridge starts.
    rig.drive(3).safe_torque_off = False
    rig.bridge.start()
    assert all(rig.drive(i).state is DeviceState.OPERATION_ENABLED for i in (1, 2, 3, 4))


def test_absent_drive_names_the_node_and_the_sdo_step(make_rig):
    rig = make_rig(node_ids=(1, 2, 3), params=bridge_params(**{"can.sdo_timeout": 0.1}),
                   start=False)
    with pytest.raises(BringUpError) as error:
        rig.bridge.start()
    assert error.value.winch == "winch_4" and error.value.node_id == 4
    assert "0x1000" in error.value.step and "no SDO response" in str(error.value)


def test_object_the_device_refuses_to_map_names_the_step(make_rig, tmp_path):
    # The EDS claims an object the emulated device does not have: the drive aborts the mapping.
    text = WINCH_DRIVE_EDS.read_text()
    extra = ("\n[2120]\nParameterName=Second force input\nObjectType=0x7\nDataType=0x0004\n"
             "AccessType=ro\nDefaultValue=0\nPDOMapping=1\n")
    eds = tmp_path / "claims_more.eds"
    eds.write_text(text + extra)
    params = bridge_params(**{"can.winch_2.eds": str(eds), "can.winch_2.force.index": 0x2120})
    rig = make_rig(params=params, start=False)
    with pytest.raises(BringUpError) as error:
        rig.bridge.start()
    assert error.value.winch == "winch_2" and "TPDO" in error.value.step
    assert "0x06040041" in str(error.value)


def test_force_read_from_another_node(make_rig):
    # winch_4's load cell sits on node 5 (here another emulated device with a force input).
    params = bridge_params(**{"can.winch_4.force.node_id": 5,
                              "can.winch_4.force.eds": str(WINCH_DRIVE_EDS)})
    rig = make_rig(node_ids=(1, 2, 3, 4, 5), params=params)
    sensor = rig.drive(5)
    assert sensor.nmt_state == "OPERATIONAL"               # started as a sensor node
    assert sensor.state is DeviceState.SWITCH_ON_DISABLED  # its drive side left alone
    expected = STIFFNESS * (0.0 - DRUM[5] - SPRING_OFFSET)  # static spring term, J-3 eq. (5)
    assert rig.wait(lambda: abs(rig.bridge.states()["winch_4"].force - expected) < 0.002)
    sensor.set_drum_angle(-0.25)
    expected = STIFFNESS * (0.25 - SPRING_OFFSET)
    assert rig.wait(lambda: abs(rig.bridge.states()["winch_4"].force - expected) < 0.002)


# ====================================================================== streaming
def test_streaming_at_200_hz_reaches_the_shafts_with_the_servo_delay(make_rig):
    rig = make_rig(history=2000)
    bridge = rig.bridge
    scale = MECHANICS.position_scale
    start = {name: safe_angle(node_id) for node_id, name in enumerate(NAMES, start=1)}
    # From safe pretension (reached at can.safe_ramp_speed: targets move in bounded steps).
    assert rig.wait(lambda: all(abs(rig.drive(i).shaft_angle - safe_angle(i)) < TOL
                                for i in (1, 2, 3, 4)))
    # A ramp of 0.4 rad/s (a new value every cycle) on top of the safe angle of each winch.
    given = stream(rig, lambda k, name: start[name] + 0.01 + 0.002 * k)
    assert rig.wait(lambda: len(given) >= 300, 10.0)
    rig.stop_stream.set()
    cycles = bridge.status().cycles
    assert rig.wait(lambda: bridge.status().cycles >= cycles + 2)   # no callback in flight
    last = dict(given[-1])
    # The last command reaches every shaft (after the delay) and the bridge reports it.
    assert rig.wait(lambda: all(abs(s.shaft_angle - last[name]) <= scale
                                for name, s in bridge.states().items()))
    counts_given = [round(command["winch_1"] / scale) for command in given]
    history = list(rig.drive(1).history)
    applied = [record.target_position for record in history]
    first = applied.index(counts_given[0])
    run = applied[first:first + len(counts_given)]
    # Every command was applied, in order, exactly once: one per SYNC.
    assert run == counts_given
    # theta_s(k) = theta_c(k - 3): 15 ms servo delay at the 5 ms SYNC period (J-3 eq. 1).
    records = history[first:first + len(counts_given)]
    for index in range(3, len(records)):
        assert records[index].position_actual == records[index - 3].target_position
    # Forces follow the static spring term for the commanded shafts.
    expected = STIFFNESS * (last["winch_2"] - DRUM[2] - SPRING_OFFSET)
    assert rig.wait(lambda: abs(bridge.states()["winch_2"].force - expected) < 0.002)
    assert not any(event.level >= DiagnosticLevel.ERROR for event in bridge.diagnostics)


def test_streaming_feedback_never_runs_ahead_of_the_delay(make_rig):
    rig = make_rig()
    bridge = rig.bridge
    scale = MECHANICS.position_scale
    base = safe_angle(1)
    issued_at: dict[int, int] = {}    # commanded counts -> cycle callback that gave it
    lags: list[int] = []
    done = threading.Event()

    def on_cycle(index: int) -> None:
        if done.is_set():
            return
        shaft = bridge.states()["winch_1"].shaft_angle
        counts = round(shaft / scale)
        if counts in issued_at:
            lags.append(index - issued_at[counts])
        angle = base + 0.002 * (len(issued_at) + 1)
        issued_at[round(angle / scale)] = index
        bridge.command({name: angle if name == "winch_1" else safe_angle(i)
                        for i, name in enumerate(NAMES, start=1)})
        if len(lags) >= 200:
            done.set()

    bridge.add_cycle_callback(on_cycle)
    assert done.wait(10.0)
    # A command given after cycle k is applied at SYNC k+1 and reaches the shaft 3 SYNCs later:
    # the feedback seen after cycle m can at best show the command of cycle m - 4.
    assert min(lags) >= 4
    assert sorted(lags)[len(lags) // 2] <= 8     # and usually within a few cycles of that


# ====================================================================== faults
def test_drive_fault_is_reported_and_sends_every_winch_to_safe_pretension(make_rig):
    rig = make_rig()
    bridge = rig.bridge
    offset = 0.3
    given = stream(rig, lambda k, name: safe_angle(NAMES.index(name) + 1) + offset)
    assert rig.wait(lambda: bridge.status().following_commands and len(given) > 20)
    assert rig.wait(lambda: abs(rig.drive(1).shaft_angle - safe_angle(1) - offset) < TOL)
    rig.drive(2).inject_fault(0x2310)
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, "winch_2", "EMCY 0x2310"))
    event = next(e for e in bridge.diagnostics if e.code == 0x2310)
    assert event.level == DiagnosticLevel.ERROR and "Current" in event.message
    assert rig.wait(lambda: bridge.states()["winch_2"].cia402_state == "FAULT")
    assert bridge.states()["winch_2"].faulted
    assert rig.has_event(DiagnosticLevel.WARN, None, "safe pretension on every winch")
    # Every healthy drive ramps back to its safe-pretension angle although commands go on.
    assert rig.wait(lambda: all(abs(rig.drive(i).shaft_angle - safe_angle(i)) < TOL
                                for i in (1, 3, 4)))
    assert rig.drive(2).state is DeviceState.FAULT
    assert bridge.command({"winch_1": safe_angle(1) + offset}) is False
    status = bridge.status()
    assert not status.accepting_commands and "winch_2" in status.safe_pretension_reason
    assert all(state.safe_pretension for state in bridge.states().values())
    assert rig.wait(lambda: abs(bridge.states()["winch_3"].force - SAFE_PRETENSION) < 0.01)
    # recover(): fault reset, re-enable, then commands are followed again.
    bridge.recover()
    assert rig.drive(2).state is DeviceState.OPERATION_ENABLED
    assert not any(s.faulted for s in bridge.states().values())
    assert rig.wait(lambda: bridge.status().following_commands)
    assert rig.wait(lambda: abs(rig.drive(2).shaft_angle - safe_angle(2) - offset) < TOL)


def test_persistent_fault_makes_recover_fail_with_the_step(make_rig):
    rig = make_rig()
    rig.drive(1).inject_fault(0x4310, persistent=True)
    assert rig.wait(lambda: rig.bridge.states()["winch_1"].cia402_state == "FAULT")
    with pytest.raises(BringUpError) as error:
        rig.bridge.recover()
    assert error.value.winch == "winch_1" and error.value.step == "fault reset"
    assert "0x4310" in str(error.value)
    rig.drive(1).clear_fault()
    rig.bridge.recover()
    assert rig.drive(1).state is DeviceState.OPERATION_ENABLED


def test_lost_heartbeat_is_detected_within_the_timeout(make_rig):
    rig = make_rig()
    bridge = rig.bridge
    given = stream(rig, lambda k, name: safe_angle(NAMES.index(name) + 1) + 0.2)
    assert rig.wait(lambda: bridge.status().following_commands and len(given) > 10)
    rig.drive(3).stop_heartbeat()
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, "winch_3", "lost heartbeat"))
    event = next(e for e in bridge.diagnostics if "lost heartbeat" in e.message)
    age = float(event.message.split("none for ")[1].split(" s")[0])
    assert HEARTBEAT_TIMEOUT <= age < HEARTBEAT_TIMEOUT + 0.5   # just past the timeout
    assert not bridge.status().following_commands
    assert rig.wait(lambda: all(abs(rig.drive(i).shaft_angle - safe_angle(i)) < TOL
                                for i in (1, 2, 3, 4)))
    with pytest.raises(BringUpError) as error:      # still silent: recovery names the step
        bridge.recover()
    assert error.value.winch == "winch_3" and error.value.step == "NMT start"
    rig.drive(3).resume_heartbeat()
    bridge.recover()
    assert rig.wait(lambda: bridge.status().following_commands)


def test_transmit_failure_is_reported_and_survived(make_rig):
    rig = make_rig(wrap_bus=InterruptibleBus)
    bridge = rig.bridge
    given = stream(rig, lambda k, name: safe_angle(NAMES.index(name) + 1) + 0.1)
    assert rig.wait(lambda: bridge.status().following_commands and len(given) > 10)
    rig.bus.send_interrupted = True
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, None, "bus error",
                                          "transmit failed"))
    assert not bridge.status().following_commands
    assert bridge.status().bus_error
    assert all(state.safe_pretension for state in bridge.states().values())
    # The drives no longer hear the bridge's heartbeat: they fault (EMCY 0x8130), which the
    # bridge still receives and reports.
    assert rig.wait(lambda: all(rig.drive(i).state is DeviceState.FAULT for i in (1, 2, 3, 4)))
    assert rig.wait(lambda: all(rig.has_event(DiagnosticLevel.ERROR, name, "EMCY 0x8130")
                                for name in NAMES))
    with pytest.raises(BridgeError, match="bus still fails"):
        bridge.recover()
    rig.bus.send_interrupted = False
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.WARN, None, "transmit works again"))
    assert rig.wait(lambda: not bridge.status().bus_error)
    bridge.recover()
    assert all(rig.drive(i).state is DeviceState.OPERATION_ENABLED for i in (1, 2, 3, 4))
    assert rig.wait(lambda: all(abs(rig.drive(i).shaft_angle - safe_angle(i) - 0.1) < TOL
                                for i in (1, 2, 3, 4)))


def test_bus_shut_down_under_the_bridge_is_reported_without_crash(make_rig):
    rig = make_rig()
    bridge = rig.bridge
    rig.bus.shutdown()
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, None, "bus error"))
    assert bridge.states()["winch_1"].safe_pretension
    cycles = bridge.status().cycles
    assert rig.wait(lambda: bridge.status().cycles > cycles + 5)   # the cycle goes on
    bridge.stop()
    assert bridge.phase is BridgePhase.STOPPED


def test_receive_failure_is_reported_and_answered_with_safe_pretension(make_rig):
    rig = make_rig(wrap_bus=InterruptibleBus)
    bridge = rig.bridge
    given = stream(rig, lambda k, name: safe_angle(NAMES.index(name) + 1) + 0.25)
    assert rig.wait(lambda: bridge.status().following_commands and len(given) > 10)
    assert rig.wait(lambda: abs(rig.drive(4).shaft_angle - safe_angle(4) - 0.25) < TOL)
    rig.bus.receive_interrupted = True
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, None, "receive failed"))
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, "winch_1", "stale feedback"))
    # The bridge still transmits: every drive is taken back to safe pretension.
    assert rig.wait(lambda: all(abs(rig.drive(i).shaft_angle - safe_angle(i)) < TOL
                                for i in (1, 2, 3, 4)))
    assert all(rig.drive(i).state is DeviceState.OPERATION_ENABLED for i in (1, 2, 3, 4))
    rig.bus.receive_interrupted = False
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.WARN, None, "receive works again"))


def test_error_frames_are_reported(make_rig):
    rig = make_rig()
    rig.rack.bus.send(can.Message(arbitration_id=0x20000004, is_error_frame=True,
                                  data=bytes(8), is_extended_id=True))
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.WARN, None, "error frame"))
    assert not any(state.faulted for state in rig.bridge.states().values())


# ====================================================================== bad input
def test_non_finite_command_is_rejected_with_safe_pretension(make_rig):
    rig = make_rig()
    bridge = rig.bridge
    angles = {name: safe_angle(i) + 0.2 for i, name in enumerate(NAMES, start=1)}
    assert rig.wait(lambda: (bridge.command(angles), bridge.status().following_commands)[1])
    with pytest.raises(CommandError, match="winch_3") as error:
        bridge.command({"winch_3": math.nan})
    assert error.value.winch == "winch_3"
    assert rig.has_event(DiagnosticLevel.ERROR, None, "rejected command for winch_3")
    assert not bridge.status().following_commands
    assert rig.wait(lambda: abs(rig.drive(1).shaft_angle - safe_angle(1)) < TOL)
    with pytest.raises(CommandError, match="32-bit"):
        bridge.command({"winch_1": 1e6})
    with pytest.raises(CommandError, match="no such winch"):
        bridge.command({"winch_9": 0.0})
    # Not latched: fresh valid commands of every winch are followed again.
    assert rig.wait(lambda: (bridge.command(angles), bridge.status().following_commands)[1])
    assert rig.wait(lambda: abs(rig.drive(1).shaft_angle - angles["winch_1"]) < TOL)


def test_stale_commands_send_every_winch_to_safe_pretension(make_rig):
    rig = make_rig()
    bridge = rig.bridge
    given = stream(rig, lambda k, name: safe_angle(NAMES.index(name) + 1) + 0.15)
    assert rig.wait(lambda: bridge.status().following_commands and len(given) > 10)
    rig.stop_stream.set()                      # the controller falls silent
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.WARN, None, "stale command"))
    assert rig.wait(lambda: all(abs(rig.drive(i).shaft_angle - safe_angle(i)) < TOL
                                for i in (1, 2, 3, 4)))
    assert not any(state.faulted for state in bridge.states().values())


def test_halt_and_recover(make_rig):
    rig = make_rig()
    bridge = rig.bridge
    bridge.halt()
    assert bridge.phase is BridgePhase.HALTED
    assert all(rig.drive(i).state is DeviceState.QUICK_STOP_ACTIVE for i in (1, 2, 3, 4))
    assert bridge.command({name: 0.0 for name in NAMES}) is False
    bridge.recover()
    assert bridge.phase is BridgePhase.RUNNING
    assert all(rig.drive(i).state is DeviceState.OPERATION_ENABLED for i in (1, 2, 3, 4))


def test_start_twice_and_recover_before_start_are_refused(make_rig):
    rig = make_rig(start=False)
    with pytest.raises(BridgeError, match="use start"):
        rig.bridge.recover()
    rig.bridge.start()
    with pytest.raises(BridgeError, match="already running"):
        rig.bridge.start()
    rig.bridge.stop()
    rig.bridge.stop()                          # idempotent
    assert all(rig.drive(i).state is DeviceState.READY_TO_SWITCH_ON for i in (1, 2, 3, 4))
    assert all(rig.drive(i).nmt_state == "PRE-OPERATIONAL" for i in (1, 2, 3, 4))
