"""A supervisor blames the other end only for silence it watched (reathm_common.watched_time):
the bridge's heartbeat consumer and stale-feedback checks, and the emulated drives' consumer
of the bridge's heartbeat, each leave out the time it was itself held up.

The stall is made by holding the supervisor's lock (its process held up: the supervisor and
the frame handlers behind that lock cannot run, frames wait unread), for longer than the
timeouts; the other end goes on, or is silent too (a stall of the whole host). The fault
matrix's rows "lost heartbeat" and "stale feedback" stay covered by test_canopen_bridge.py:
a silence watched in full is still found, here too after a hold-up."""
from __future__ import annotations

import math
import time
import uuid

import can
import canopen
import pytest

from reathm_common.watched_time import WatchedTime
from reathm_sim.cia402_emulator import (
    WINCH_DRIVE_EDS,
    EMCY_HEARTBEAT_ERROR,
    DeviceState,
    EmulatedDriveRack,
)
from reathm_winch_driver.canopen_bridge import DiagnosticLevel
from test_canopen_bridge import bridge_params, make_rig, safe_angle, stream  # noqa: F401

NAMES = ("winch_1", "winch_2", "winch_3", "winch_4")
WAIT = 3.0          # s, upper bound of every wait on an event
HEARTBEAT_TIMEOUT = 0.4     # s, the bridge's, in these tests
FEEDBACK_TIMEOUT = 0.3      # s
BRIDGE_HOLD = 0.45          # s, the bridge's hold-up: past both timeouts, under their sum
CONSUMER_TIME = 0.4         # s, an emulated drive's heartbeat consumer time (0x1016)
DRIVE_HOLD = 0.5            # s, the drive's hold-up: past its consumer time
pytestmark = pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning")


# ---------------------------------------------------------------- WatchedTime on its own
def test_runs_late_by_less_than_the_threshold_are_no_hold_up_however_many():
    watched = WatchedTime(threshold=0.06, horizon=1.0)
    for k in range(20):                 # every run 50 ms late: jitter, never left out
        assert watched.ran(10.0 + 0.1 * k + 0.05, 10.0 + 0.1 * k) == 0.0
    assert watched.silence(10.0, 12.0, cap=1.0) == pytest.approx(2.0)
    assert watched.silence(None, 12.0, cap=1.0) == math.inf


def test_a_late_run_is_a_hold_up_from_its_due_time_and_leaves_the_silence():
    watched = WatchedTime(threshold=0.06, horizon=1.0)
    assert watched.ran(10.5, 10.0) == pytest.approx(0.5)          # held up 10.0 .. 10.5
    assert watched.silence(9.95, 10.51, cap=1.0) == pytest.approx(0.56 - 0.5)
    # A reception during the hold-up: only the part after it is left out.
    assert watched.silence(10.2, 10.51, cap=1.0) == pytest.approx(0.31 - 0.3)
    # A reception after it: the whole time counts.
    assert watched.silence(10.505, 10.6, cap=1.0) == pytest.approx(0.095)


def test_the_silence_is_shortened_by_the_cap_at_most():
    watched = WatchedTime(threshold=0.0, horizon=10.0)
    for k in range(5):                  # stalled 0.9 s of every second
        watched.ran(10.0 + k + 1.0, 10.0 + k + 0.1)
    assert watched.unwatched(10.0, 15.0) == pytest.approx(4.5)
    assert watched.silence(10.0, 15.0, cap=0.35) == pytest.approx(5.0 - 0.35)


def test_hold_ups_that_overlap_merge_and_old_ones_are_forgotten():
    watched = WatchedTime(threshold=0.0, horizon=0.5)
    watched.ran(10.2, 10.0)
    watched.ran(10.3, 10.1)            # due inside the last: one hold-up 10.0 .. 10.3
    assert watched.unwatched(9.0, 10.4) == pytest.approx(0.3)
    watched.ran(11.0, 11.0)            # on time, a second later: the hold-up is forgotten
    assert watched.unwatched(9.0, 11.0) == 0.0


@pytest.mark.parametrize("threshold, horizon", [(-0.1, 1.0), (math.nan, 1.0), (0.1, 0.0),
                                                (0.1, math.inf)])
def test_bad_settings_are_refused(threshold, horizon):
    with pytest.raises(ValueError):
        WatchedTime(threshold=threshold, horizon=horizon)


# ---------------------------------------------------------------- the bridge held up
def _params(**overrides) -> dict:
    """Bridge timeouts well under the hold-up; the drives' consumer well over it, so that only
    the bridge's own verdict is tested."""
    return bridge_params(**{"can.heartbeat_timeout": HEARTBEAT_TIMEOUT,
                            "can.feedback_timeout": FEEDBACK_TIMEOUT,
                            "can.drive_heartbeat_timeout": 2.0, **overrides})


def _following(rig) -> None:
    given = stream(rig, lambda k, name: safe_angle(NAMES.index(name) + 1) + 0.1)
    assert rig.wait(lambda: rig.bridge.status().following_commands and len(given) > 10)


def _hold(lock, seconds: float) -> None:
    """The stall: the lock's owner cannot run for ``seconds``."""
    with lock:
        time.sleep(seconds)


def _faults(rig) -> list[str]:
    return [event.message for event in rig.bridge.diagnostics
            if event.level == DiagnosticLevel.ERROR]


def test_a_bridge_held_up_past_its_timeouts_blames_no_drive(make_rig):
    rig = make_rig(params=_params())
    bridge = rig.bridge
    _following(rig)
    _hold(bridge._lock, BRIDGE_HOLD)
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.WARN, None, "CAN cycle held up"))
    cycles = bridge.status().cycles
    # Well past the feedback timeout of cycles after the stall: fresh TPDOs and heartbeats.
    assert rig.wait(lambda: bridge.status().cycles > cycles + 60)
    assert _faults(rig) == []
    assert bridge.status().following_commands


def test_the_first_cycle_of_a_run_is_due_at_its_slot_not_held_up_since_ever(make_rig):
    before = time.monotonic()
    rig = make_rig(params=_params())
    _following(rig)
    # A hold-up reaching back before the run would shorten every silence judged after it.
    assert all(start >= before for start, _ in rig.bridge._watched._held_up)


def test_a_drive_that_went_silent_before_the_bridge_was_held_up_is_still_found(make_rig):
    rig = make_rig(params=_params())
    bridge = rig.bridge
    _following(rig)
    rig.drive(3).stop_heartbeat()
    _hold(bridge._lock, BRIDGE_HOLD)
    released = time.monotonic()
    assert rig.wait(lambda: rig.has_event(DiagnosticLevel.ERROR, "winch_3", "lost heartbeat"))
    found_after = time.monotonic() - released
    # Silent a heartbeat period at most before the hold, the drive is lost once the bridge
    # has watched the rest of the timeout after it: not at once (on the wall clock it was
    # silent past the timeout when the hold ended), nor much later.
    assert 0.1 <= found_after < HEARTBEAT_TIMEOUT + 0.25
    event = next(e for e in bridge.diagnostics if "lost heartbeat" in e.message)
    watched = float(event.message.split("none for ")[1].split(" s")[0])
    assert HEARTBEAT_TIMEOUT <= watched < HEARTBEAT_TIMEOUT + 0.1
    assert "the rest the bridge held up" in event.message
    assert not bridge.status().following_commands
    assert not any("heartbeat" in message for message in _faults(rig)
                   if "winch_3" not in message and "node 3" not in message)


# ---------------------------------------------------------------- an emulated drive held up
@pytest.fixture()
def drive_and_master():
    channel = f"holdup-{uuid.uuid4().hex}"
    rack = EmulatedDriveRack.on_virtual_channel(channel, [5])
    bus = can.Bus(interface="virtual", channel=channel)
    network = canopen.Network(bus)
    network.NOTIFIER_CYCLE = 0.05
    network.connect()
    master = network.add_node(5, str(WINCH_DRIVE_EDS))
    emcy = []
    master.emcy.add_callback(lambda error: emcy.append(error.code))
    master.sdo[0x1016][1].raw = (127 << 16) | round(CONSUMER_TIME * 1e3)   # node 127
    for controlword in (0x06, 0x07, 0x0F):
        master.sdo[0x6040].raw = controlword
    yield rack[5], network, emcy
    network.disconnect()
    rack.close()


_FAULTED = (DeviceState.FAULT_REACTION_ACTIVE, DeviceState.FAULT)


def _master_heartbeat(network):
    return network.send_periodic(0x77F, [0x05], 0.05)


def test_an_emulated_drive_held_up_with_its_master_does_not_fault(drive_and_master):
    drive, network, emcy = drive_and_master
    heartbeat = _master_heartbeat(network)
    assert drive.wait_until(lambda: drive._consumer_last is not None, WAIT)
    # The whole host stalls: the master sends nothing, the drive's process does not run.
    heartbeat.stop()
    _hold(drive._lock, DRIVE_HOLD)
    heartbeat = _master_heartbeat(network)
    # Several consumer times of watching after it: no fault.
    assert not drive.wait_until(lambda: drive.state in _FAULTED, 3 * CONSUMER_TIME)
    heartbeat.stop()
    assert EMCY_HEARTBEAT_ERROR not in emcy


def test_an_emulated_drive_that_watched_its_master_go_silent_faults(drive_and_master):
    drive, network, emcy = drive_and_master
    heartbeat = _master_heartbeat(network)
    assert drive.wait_until(lambda: drive._consumer_last is not None, WAIT)
    heartbeat.stop()
    lost = time.monotonic()
    assert drive.wait_until(lambda: drive.state is DeviceState.FAULT, WAIT)
    assert time.monotonic() - lost < CONSUMER_TIME + 0.2   # the consumer time and a watch
    assert drive.error_code == EMCY_HEARTBEAT_ERROR


def test_a_master_that_went_silent_before_the_drive_was_held_up_is_still_lost(
        drive_and_master):
    drive, network, emcy = drive_and_master
    heartbeat = _master_heartbeat(network)
    assert drive.wait_until(lambda: drive._consumer_last is not None, WAIT)
    heartbeat.stop()
    _hold(drive._lock, DRIVE_HOLD)  # silent before and after: its watched part is enough
    assert drive.wait_until(lambda: drive.state is DeviceState.FAULT, WAIT)
    assert drive.error_code == EMCY_HEARTBEAT_ERROR
