"""Faults injected into the CANopen bridge against the project's emulated CiA 402 drives on
python-can's virtual bus: forged and malformed frames, implausible feedback, commands outside
the force window, a flood of events, stop() during start(), and settings outside the rig's
force bounds.

Frames are forged on the emulators' own bus (``rig.rack.bus``): the bridge receives them, the
emulated drives do not (a virtual bus does not hand a frame back to its sender), so a drive
acts only on what the bridge sends it. Every wait is on an event or condition with a timeout.

Fault -> expected reaction -> test:

* TPDO claiming FAULT and 100 rad -> implausible shaft angle and drive FAULT latched; the
  target is not copied, the shaft goes from the last good target to safe pretension at
  can.safe_ramp_speed, never past it -> test_forged_fault_frame_keeps_the_shaft_...
* drum encoder glitch of +100 rad -> implausible drum angle latched, targets bounded by the
  force window at the last plausible drum angle -> test_drum_glitch_is_a_feedback_fault_...
* drum reading that stays far off -> recover() refused (step "check feedback"); stop() and
  start() take it as the new reference -> test_drum_reading_that_stays_off_...
* drum TPDO forged before the drive is started -> judged against the drum angle read by SDO
  at bring-up: refused, fault latched, safe pretension at the true drum
  -> test_drum_tpdo_forged_before_nmt_start_is_not_the_reference
* safe-pretension target beyond 0x607A's 32-bit range -> the target stops at the range end,
  the cycle keeps running -> test_target_saturates_at_the_32_bit_range_of_the_target_position
* PDO / heartbeat / EMCY of the wrong length -> rejected before decoding, counted in
  status().rejected_frames, reported once -> test_frames_of_the_wrong_length_...
* frame on the bridge's own RPDO COB-ID -> rejected, counted -> test_frame_on_the_bridges_...
* command outside [f_min, f_max] -> target clamped into the force window, moved at most
  max_speed, counted in status().limited_commands -> test_command_outside_the_force_window_...
* flood of 3,000 EMCY error resets after a fault -> latched fault's first report kept
  (latched_faults, diagnostics, first out of drain_diagnostics), the resets reported once
  with their count -> test_latched_fault_report_survives_a_flood_of_error_resets
* stop() from another thread during start() -> start() raises BringUpCancelled (no drive
  blamed), nothing runs on after stop() returned -> test_stop_during_start_wins
* safe pretension / force bounds / max_speed outside their limits -> ParameterError naming
  the key -> test_force_settings_outside_the_rig_bounds_..., test_bad_max_speed_...
"""
from __future__ import annotations

import math
import struct
import threading
import uuid

import can
import pytest

from reathm_common.params import ParameterError, load_parameter_files
from reathm_sim.cia402_emulator import DeviceState, EmulatedDriveRack, InterruptibleBus
from reathm_winch_driver.canopen_bridge import (
    BridgePhase,
    BringUpCancelled,
    BringUpError,
    CanopenBridge,
    DiagnosticLevel,
    bridge_config_from_params,
)

from test_canopen_bridge import (  # noqa: F401  (make_rig is a fixture)
    DRUM,
    FORCE_MAX,
    FORCE_MIN,
    MECHANICS,
    NAMES,
    REPO,
    SAFE_PRETENSION,
    SPRING_OFFSET,
    STIFFNESS,
    TOL,
    WAIT,
    bridge_params,
    make_rig,
    safe_angle,
    stream,
)

pytestmark = pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning")

SCALE = MECHANICS.position_scale
STATUSWORD_FAULT = 0x0218          # FAULT, voltage enabled, remote (CiA 402 statusword)
SAFE_RAMP_COUNTS = 5.0 * 0.005 / SCALE   # can.safe_ramp_speed x can.sync_period, counts
FORCE_TOL = STIFFNESS * MECHANICS.drum_scale   # N, the drum reading is quantised
TWO = NAMES[:2]


def spring_force(shaft_counts: int, drum_angle: float) -> float:
    """Static clockspring term of J-3 eq. (5) at a shaft position in counts."""
    return STIFFNESS * (shaft_counts * SCALE - drum_angle - SPRING_OFFSET)


def forge(rig, cob_id: int, data: bytes) -> None:
    rig.rack.bus.send(can.Message(arbitration_id=cob_id, data=data, is_extended_id=False))


def follow(rig, angles: dict[str, float]) -> list:
    """Stream fixed commands and wait until every shaft is there."""
    given = stream(rig, lambda k, name: angles[name])
    assert rig.wait(lambda: rig.bridge.status().following_commands and all(
        abs(rig.drive(i).shaft_angle - angles[name]) < TOL
        for i, name in enumerate(rig.bridge.winch_names, start=1)))
    return given


# ====================================================================== forged feedback
def test_forged_fault_frame_keeps_the_shaft_where_the_last_good_target_put_it(make_rig):
    rig = make_rig(node_ids=(1, 2), params=bridge_params(names=TWO), history=4000)
    bridge = rig.bridge
    good = {name: safe_angle(i) + 0.3 for i, name in enumerate(TWO, start=1)}   # 12.4 N
    follow(rig, good)
    drive = rig.drive(1)
    last_good = round(good["winch_1"] / SCALE)
    assert drive.target_angle == pytest.approx(good["winch_1"], abs=SCALE)
    sync_before = drive.sync_count
    # ONE frame on winch_1's TPDO 1: statusword FAULT, position actual 100 rad.
    forge(rig, 0x181, struct.pack("<Hi", STATUSWORD_FAULT, round(100.0 / SCALE)))
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, "winch_1",
                                          "implausible shaft angle"))
    assert rig.has_event(DiagnosticLevel.ERROR, "winch_1", "drive in FAULT")
    # The reaction: safe pretension on every winch, reached at can.safe_ramp_speed.
    assert rig.wait(lambda: all(abs(rig.drive(i).shaft_angle - safe_angle(i)) < TOL
                                for i in (1, 2)))
    assert rig.wait(lambda: abs(bridge.states()["winch_1"].force - SAFE_PRETENSION) < 0.01)
    assert drive.state is DeviceState.OPERATION_ENABLED     # the drive never faulted
    status = bridge.status()
    assert not status.following_commands and status.implausible_samples >= 1
    assert any("implausible shaft angle" in fault for fault in status.latched_faults)
    # What the drive acted on from the forged frame on: never beyond the last good target,
    # never a step faster than the safe ramp, never a force outside [f_min, f_max].
    records = [record for record in drive.history if record.sync_index > sync_before]
    assert records and records[-1].position_actual == pytest.approx(
        round(safe_angle(1) / SCALE), abs=TOL / SCALE)
    assert max(record.position_actual for record in records) <= last_good + 1
    assert max(record.target_position for record in records) <= last_good + 1
    steps = [abs(b.target_position - a.target_position) for a, b in zip(records, records[1:])]
    assert max(steps) <= SAFE_RAMP_COUNTS + 1
    forces = [spring_force(record.position_actual, DRUM[1]) for record in records]
    assert FORCE_MIN <= min(forces) and max(forces) <= FORCE_MAX
    # One forged frame is not a broken drive: recover() and commands are followed again.
    bridge.recover()
    assert rig.wait(lambda: bridge.status().following_commands)
    assert rig.wait(lambda: abs(drive.shaft_angle - good["winch_1"]) < TOL)


def test_drum_glitch_is_a_feedback_fault_and_bounds_the_targets(make_rig):
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]), history=4000)
    bridge = rig.bridge
    drive = rig.drive(1)
    wanted = 12.0   # N
    # A controller that trusts the drum reading: theta_c = theta_w + f / k + theta_0 (J-3 (7)).
    commanded: list[float] = []

    def naive_controller(_index: int) -> None:
        drum = bridge.states()["winch_1"].drum_angle
        if math.isfinite(drum):
            commanded.append(drum + wanted / STIFFNESS + SPRING_OFFSET)
            bridge.command({"winch_1": commanded[-1]})

    bridge.add_cycle_callback(naive_controller)
    assert rig.wait(lambda: bridge.status().following_commands
                    and abs(drive.force - wanted) < 0.01)
    sync_before = drive.sync_count
    glitch = round((DRUM[1] + 100.0) / MECHANICS.drum_scale)
    forge(rig, 0x281, struct.pack("<ii", glitch, round(wanted / MECHANICS.force_scale)))
    # What a controller that saw the glitch asks for: about 101 rad (810 N at the true drum).
    bridge.command({"winch_1": DRUM[1] + 100.0 + wanted / STIFFNESS + SPRING_OFFSET})
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, "winch_1",
                                          "implausible drum angle"))
    assert rig.wait(lambda: abs(drive.shaft_angle - safe_angle(1)) < TOL)
    state = bridge.states()["winch_1"]
    assert state.reference_drum_angle == pytest.approx(DRUM[1], abs=MECHANICS.drum_scale)
    assert state.commanded_force == pytest.approx(SAFE_PRETENSION, abs=FORCE_TOL)
    records = [record for record in drive.history if record.sync_index > sync_before]
    forces = [spring_force(record.target_position, DRUM[1]) for record in records]
    assert FORCE_MIN - FORCE_TOL <= min(forces) and max(forces) <= FORCE_MAX + FORCE_TOL
    # The glitch was one sample: the next ones are plausible again, so recover() is allowed.
    assert not bridge.states()["winch_1"].drum_angle > 100.0
    bridge.recover()
    assert rig.wait(lambda: bridge.status().following_commands
                    and abs(drive.force - wanted) < 0.01)


def test_burst_of_plausible_drum_frames_cannot_walk_the_reference(make_rig):
    """Each forged frame moves 0.09 rad, less than max_speed allows in one SYNC period (0.1
    rad), but 50 of them arrive back to back: motion credit is given once per SYNC, so the
    later ones are dropped and the reference moves no faster than the drum could."""
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]), history=4000)
    bridge, drive = rig.bridge, rig.drive(1)
    wanted = 12.0   # N
    follow(rig, {"winch_1": DRUM[1] + wanted / STIFFNESS + SPRING_OFFSET})
    rejected_before = bridge.status().rejected_frames
    sync_before = drive.sync_count
    references = []
    for k in range(1, 51):
        counts = round((DRUM[1] + 0.09 * k) / MECHANICS.drum_scale)
        forge(rig, 0x281, struct.pack("<ii", counts, round(wanted / MECHANICS.force_scale)))
        references.append(bridge.states()["winch_1"].reference_drum_angle)
    syncs = drive.sync_count - sync_before
    # At most one step of credit per SYNC during the burst, plus the one in hand.
    assert max(references) - DRUM[1] <= 0.1 * (syncs + 1) + 2 * MECHANICS.drum_scale, (
        references, syncs)
    assert max(references) - DRUM[1] < 4.6 / 2   # the unpaced walk reached 4.6 rad
    assert rig.wait(lambda: bridge.status().rejected_frames > rejected_before
                    and drive.sync_count > sync_before + 40)
    # The burst was seen for what it is (a repeat dropped, then a feedback fault latched)
    # and the reference is the true drum again; every target kept the force in bounds.
    assert bridge.states()["winch_1"].reference_drum_angle == pytest.approx(
        DRUM[1], abs=2 * MECHANICS.drum_scale)
    records = [record for record in drive.history if record.sync_index > sync_before]
    forces = [spring_force(record.target_position, DRUM[1]) for record in records]
    assert records and max(forces) <= FORCE_MAX + FORCE_TOL


def test_drum_reading_that_stays_off_refuses_recover_until_restart(make_rig):
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]))
    bridge = rig.bridge
    drive = rig.drive(1)
    assert rig.wait(lambda: abs(drive.shaft_angle - safe_angle(1)) < TOL)
    drive.set_drum_angle(DRUM[1] + 5.0)        # the encoder jumps and stays there
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, "winch_1",
                                          "implausible drum angle"))
    # The target stays bounded by the last plausible drum angle: the shaft does not follow,
    # however long the reading stays off. (60 SYNCs are more than the 50 periods of max_speed
    # the 5 rad take: the refused SYNCs used to credit the reading until it was taken, sooner
    # when the cycle was held up and its SYNCs went out late. test_canopen_policy_refused.py)
    cycles = bridge.status().cycles
    assert rig.wait(lambda: bridge.status().cycles > cycles + 60, 2 * WAIT)
    assert abs(drive.shaft_angle - safe_angle(1)) < TOL
    assert bridge.states()["winch_1"].reference_drum_angle == pytest.approx(
        DRUM[1], abs=MECHANICS.drum_scale)
    with pytest.raises(BringUpError) as error:
        bridge.recover()
    assert error.value.winch == "winch_1" and error.value.step == "check feedback"
    assert "drum angle" in str(error.value) and "stop() and start()" in str(error.value)
    # A new session takes the reading as it is (the operator has checked the encoder).
    bridge.stop()
    bridge.start()
    assert rig.wait(lambda: abs(drive.shaft_angle - (safe_angle(1) + 5.0)) < TOL, 2 * WAIT)
    assert not any(state.faulted for state in bridge.states().values())


def test_drum_tpdo_forged_before_nmt_start_is_not_the_reference(make_rig):
    """A TPDO with a drum angle 10 rad off, received just before the drive is started: the
    bridge judges it against the drum angle it read by SDO at bring-up (not as the first
    sample), so safe pretension is held at the true drum, not 80 N above it."""
    forged_drum = DRUM[1] + 10.0
    forged = {}

    class ForgingBus(InterruptibleBus):
        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            if msg.arbitration_id == 0 and bytes(msg.data) == b"\x01\x01" and not forged:
                forged["frame"] = True      # NMT start of node 1: the forged TPDO goes first
                forge(rig, 0x281, struct.pack("<ii", round(forged_drum / MECHANICS.drum_scale),
                                              round(SAFE_PRETENSION / MECHANICS.force_scale)))
            super().send(msg, timeout)

    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]), wrap_bus=ForgingBus,
                   start=False, history=4000)
    bridge = rig.bridge
    drive = rig.drive(1)
    bridge.start()
    assert forged
    assert rig.has_event(DiagnosticLevel.ERROR, "winch_1", "implausible drum angle")
    state = bridge.states()["winch_1"]
    assert state.reference_drum_angle == pytest.approx(DRUM[1], abs=MECHANICS.drum_scale)
    # Long enough for the safe ramp (5 rad/s) to cover the 10 rad it would have gone.
    cycles = bridge.status().cycles
    assert rig.wait(lambda: bridge.status().cycles > cycles + 500, 4 * WAIT)
    forces = [spring_force(record.position_actual, DRUM[1]) for record in drive.history]
    assert max(forces) <= FORCE_MAX + FORCE_TOL
    assert abs(drive.shaft_angle - safe_angle(1)) < TOL
    bridge.recover()      # the forged sample was one: the drum reads plausibly again
    assert rig.wait(lambda: not bridge.status().latched_faults)


def test_target_saturates_at_the_32_bit_range_of_the_target_position():
    """A drum near the end of the shaft encoder's 32-bit range: the safe-pretension target
    lies beyond 0x607A's range; the target stops at its end, the cycle keeps running."""
    limit = (2 ** 31 - 1) * SCALE                    # rad, the highest target position
    drum = limit - 1.0                               # safe angle = limit + 0.3 rad
    channel = f"bridge-{uuid.uuid4().hex}"
    rack = EmulatedDriveRack.on_virtual_channel(
        channel, (1,), mechanics=MECHANICS, drum_angles={1: drum},
        shaft_angles={1: drum + 0.3 + SPRING_OFFSET})
    bus = can.Bus(interface="virtual", channel=channel)
    bridge = CanopenBridge(bus, bridge_params(names=NAMES[:1]))
    try:
        bridge.start()
        assert bridge.wait_until(lambda: bridge.states()["winch_1"].target_shaft_angle
                                 >= limit - SCALE / 2, WAIT)
        cycles = bridge.status().cycles
        assert bridge.wait_until(lambda: bridge.status().cycles > cycles + 20, WAIT)
        assert bridge.states()["winch_1"].target_shaft_angle == pytest.approx(limit, abs=SCALE)
        assert not any("internal error" in event.message for event in bridge.diagnostics)
        assert bridge.wait_until(lambda: abs(rack[1].shaft_angle - limit) < TOL, WAIT)
    finally:
        bridge.stop()
        bus.shutdown()
        rack.close()


# ====================================================================== malformed frames
def test_frames_of_the_wrong_length_are_rejected_and_counted(make_rig):
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]))
    bridge = rig.bridge
    assert rig.wait(lambda: abs(rig.drive(1).shaft_angle - safe_angle(1)) < TOL)
    bad = [(0x181, bytes(3)), (0x181, struct.pack("<Hi", STATUSWORD_FAULT, 1) + bytes(2)),
           (0x181, b""), (0x281, bytes(7)), (0x701, b""), (0x081, bytes(3)),
           (0x581, bytes(4)), (0x000, bytes(1))]
    for cob_id, data in bad:
        forge(rig, cob_id, data)
    assert rig.wait(lambda: bridge.status().rejected_frames == len(bad))
    assert rig.has_event(DiagnosticLevel.WARN, None, "rejected 3-byte frame on COB-ID 0x181",
                         "TPDO 1 of winch_1 drive (node 1): 6 bytes")
    assert rig.has_event(DiagnosticLevel.WARN, None, "rejected 8-byte frame on COB-ID 0x181")
    assert rig.has_event(DiagnosticLevel.WARN, None, "rejected 0-byte frame on COB-ID 0x701")
    # Nothing of them was decoded: no fault, the drive still reported as it is.
    state = bridge.states()["winch_1"]
    assert state.cia402_state == "OPERATION ENABLED" and not state.faulted
    assert bridge.status().accepting_commands and not bridge.status().latched_faults
    assert abs(state.shaft_angle - safe_angle(1)) < TOL


def test_frame_on_the_bridges_own_rpdo_cob_id_is_rejected(make_rig):
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]))
    bridge = rig.bridge
    assert rig.wait(lambda: abs(rig.drive(1).shaft_angle - safe_angle(1)) < TOL)
    target = round(bridge.states()["winch_1"].target_shaft_angle / SCALE)
    forge(rig, 0x201, struct.pack("<Hi", 0x000F, target))   # what the bridge sends anyway
    assert rig.wait(lambda: bridge.status().rejected_frames == 1)
    assert rig.has_event(DiagnosticLevel.WARN, None, "COB-ID 0x201", "sent by this bridge only")
    assert not bridge.status().latched_faults


# ====================================================================== commands
def test_command_outside_the_force_window_is_clamped_and_rate_limited(make_rig):
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]), history=4000)
    bridge = rig.bridge
    drive = rig.drive(1)
    assert rig.wait(lambda: abs(drive.shaft_angle - safe_angle(1)) < TOL)
    sync_before = drive.sync_count
    stream(rig, lambda k, name: safe_angle(1) + 100.0)      # 810 N asked, f_max = 50 N
    top = DRUM[1] + FORCE_MAX / STIFFNESS + SPRING_OFFSET
    assert rig.wait(lambda: abs(drive.shaft_angle - top) < TOL)
    assert bridge.status().following_commands and bridge.status().limited_commands > 0
    assert rig.has_event(DiagnosticLevel.WARN, "winch_1", "command of winch_1 limited")
    records = [record for record in drive.history if record.sync_index > sync_before]
    steps = [b.target_position - a.target_position for a, b in zip(records, records[1:])]
    assert max(steps) <= 20.0 * 0.005 / SCALE + 1             # max_speed x sync_period
    assert max(spring_force(r.target_position, DRUM[1]) for r in records) <= FORCE_MAX + FORCE_TOL
    assert drive.force <= FORCE_MAX + FORCE_TOL


# ====================================================================== diagnostics
def test_latched_fault_report_survives_a_flood_of_error_resets(make_rig):
    rig = make_rig(node_ids=(1, 2), params=bridge_params(names=TWO))
    bridge = rig.bridge
    rig.drive(2).inject_fault(0x2310)
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, "winch_2", "EMCY 0x2310"))
    flood = 3000
    for _ in range(flood):
        forge(rig, 0x082, bytes(8))                          # EMCY "error reset"

    def resets() -> int:
        return sum(event.count for event in bridge.diagnostics
                   if event.message.startswith("EMCY error reset from winch_2"))

    assert rig.wait(lambda: resets() == flood, 30.0), resets()
    reports = [event for event in bridge.diagnostics
               if event.message.startswith("EMCY error reset from winch_2")]
    assert len(reports) <= 10 and any(event.count > 1 for event in reports)
    first = bridge.latched_faults[0]
    assert first.level == DiagnosticLevel.ERROR and first.code == 0x2310
    assert first in bridge.diagnostics
    drained = bridge.drain_diagnostics()
    assert drained[0] is first
    assert "winch_2" in bridge.status().latched_faults[0]


# ====================================================================== stop during start
def test_stop_during_start_wins(make_rig):
    params = bridge_params(**{"can.transition_timeout": 5.0})
    rig = make_rig(params=params, start=False)
    bridge = rig.bridge
    rig.drive(4).safe_torque_off = True        # start() would wait 5 s for winch_4, then fail
    outcome: list[BaseException | None] = []

    def start() -> None:
        try:
            bridge.start()
        except BaseException as error:   # noqa: BLE001 - handed to the test
            outcome.append(error)
        else:
            outcome.append(None)

    starter = threading.Thread(target=start, name="start")
    starter.start()
    assert rig.wait(lambda: rig.drive(4).state is DeviceState.SWITCHED_ON)
    bridge.stop()
    events_at_stop = len(bridge.diagnostics)
    cycles_at_stop = bridge.status().cycles
    starter.join(WAIT)
    assert not starter.is_alive()
    (error,) = outcome
    assert isinstance(error, BringUpCancelled), error
    assert not isinstance(error, BringUpError) and "stop()" in str(error)
    assert bridge.phase is BridgePhase.STOPPED
    assert not rig.has_event(DiagnosticLevel.ERROR, "winch_4", "enable operation")
    assert all(rig.drive(i).state is DeviceState.READY_TO_SWITCH_ON for i in (1, 2, 3))
    assert all(rig.drive(i).nmt_state == "PRE-OPERATIONAL" for i in (1, 2, 3, 4))
    # Nothing ran on after stop() returned: no event, no cycle.
    assert len(bridge.diagnostics) == events_at_stop
    assert bridge.status().cycles == cycles_at_stop
    # The same bridge starts once the cause is gone.
    rig.drive(4).safe_torque_off = False
    bridge.start()
    assert all(rig.drive(i).state is DeviceState.OPERATION_ENABLED for i in (1, 2, 3, 4))


# ====================================================================== configuration
@pytest.mark.parametrize("overrides, key", [
    ({"can.winch_2.safe_pretension": 500.0}, "can.winch_2.safe_pretension"),
    ({"rig.safe_pretension": 500.0}, "rig.safe_pretension"),
    ({"rig.safe_pretension": FORCE_MIN}, "rig.safe_pretension"),
    ({"rig.force_max": 0.5}, "rig.force_max"),
    ({"rig.force_min": 0.0}, "rig.force_min"),
    ({"rig.force_min": [1.0, 1.0]}, "rig.force_min"),   # per cable, but not one per cable
    ({"rig.cable_names": ["winch_1", "winch_2", "winch_4"]}, "can.winches"),   # no winch_3
])
def test_force_settings_outside_the_rig_bounds_name_their_key(overrides, key):
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(bridge_params(**overrides))
    assert error.value.key == key


def test_missing_force_bounds_name_the_rig_key():
    params = bridge_params()
    del params["rig.force_max"]
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(params)
    assert error.value.key == "rig.force_max"


def test_force_bounds_come_from_the_rig_file():
    files = [REPO / "config/rigs/barge_configuration_2.yaml",
             REPO / "config/can/winch_drives.yaml"]
    params = load_parameter_files(files)
    config = bridge_config_from_params(params)
    winch = config.winch("winch_1")
    assert (winch.force_min, winch.force_max) == (params["rig.force_min"], params["rig.force_max"])
    assert winch.max_speed == params["can.max_speed"]
    params["can.winch_3.safe_pretension"] = params["rig.force_max"] * 10
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(params)
    assert error.value.key == "can.winch_3.safe_pretension"
    params = load_parameter_files(files)
    params["rig.safe_pretension"] = params["rig.force_max"] * 10
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(params)
    assert error.value.key == "rig.safe_pretension"


def test_per_cable_force_bounds():
    params = bridge_params(**{"rig.cable_names": list(NAMES),
                              "rig.force_max": [50.0, 40.0, 30.0, 20.0]})
    config = bridge_config_from_params(params)
    assert [winch.force_max for winch in config.winches] == [50.0, 40.0, 30.0, 20.0]
    low, high = config.winch("winch_4").target_window_counts(0.0)
    assert STIFFNESS * (high * SCALE - SPRING_OFFSET) <= 20.0
    assert STIFFNESS * (low * SCALE - SPRING_OFFSET) >= FORCE_MIN


@pytest.mark.parametrize("overrides, key", [
    ({"can.winch_2.max_speed": 0.0}, "can.winch_2.max_speed"),
    ({"can.winch_2.max_speed": -3.0}, "can.winch_2.max_speed"),
    ({"can.max_speed": 1e5}, "can.max_speed"),
    ({"can.max_speed": math.nan}, "can.max_speed"),
    ({"can.max_speed": 1e-4}, "can.max_speed"),               # less than a count per cycle
    ({"can.max_speed": 4.0}, "can.safe_ramp_speed"),          # slower than the safe ramp
    # A force window of 1e-4 N is 1.25e-5 rad: narrower than 4 counts of the shaft encoder.
    ({"rig.force_min": 9.99995, "rig.force_max": 10.00005}, "can.winch_1.position_scale"),
])
def test_bad_max_speed_and_scale_name_their_key(overrides, key):
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(bridge_params(**overrides))
    assert error.value.key == key


@pytest.mark.parametrize("source", ["force", "drum_angle"])
@pytest.mark.parametrize("index", [0x6040, 0x6041, 0x6060, 0x6061, 0x607A])
def test_a_signal_pointed_at_the_drives_control_or_state_objects_is_refused(source, index):
    """A force (or drum) source on the statusword, the controlword, a mode or the target would
    read the bridge's own command words as a measurement."""
    with pytest.raises(ParameterError) as error:
        bridge_config_from_params(bridge_params(**{f"can.winch_2.{source}.index": index}))
    assert error.value.key == f"can.winch_2.{source}.index"
    assert "not a measurement" in str(error.value)
