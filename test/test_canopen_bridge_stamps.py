"""The CAN bridge labels every TPDO by its frame's reception stamp on python-can's virtual bus
(the stamps and the recorded SYNC send times share the frame clock, time.time()), against an
emulated CiA 402 drive; a bus stamping in another clock falls back to the processing interval,
reported once. Both counts are in the bridge's status."""
from __future__ import annotations

import time

import can

from reathm_winch_driver.canopen_bridge import DiagnosticLevel

from test_canopen_bridge import NAMES, WAIT, bridge_params, make_rig  # noqa: F401 (fixture)


def test_every_tpdo_on_the_virtual_bus_is_labelled_by_its_stamp(make_rig):
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]))
    policy = rig.bridge._policy
    cycles = rig.bridge.status().cycles
    assert rig.wait(lambda: rig.bridge.status().cycles > cycles + 40)
    with rig.bridge._lock:
        stamped, unstamped = policy.stamped_samples, policy.unstamped_samples
    assert stamped > 40 and unstamped == 0, (stamped, unstamped)
    assert not rig.bridge.status().latched_faults
    assert not rig.has_event(DiagnosticLevel.WARN, None, "no usable reception timestamp")


def test_the_status_reports_how_the_tpdos_were_labelled(make_rig):
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]))
    cycles = rig.bridge.status().cycles
    assert rig.wait(lambda: rig.bridge.status().cycles > cycles + 40)
    status = rig.bridge.status()
    assert status.stamped_samples > 40 and status.unstamped_samples == 0, status


class MonotonicStamps(can.BusABC):
    """The bridge's bus, stamping received frames with the monotonic clock (as an interface
    with its own time base would)."""

    def __init__(self, inner: can.BusABC):
        self._inner = inner
        super().__init__(channel=inner.channel_info)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._inner.send(msg, timeout)

    def _recv_internal(self, timeout):
        msg = self._inner.recv(timeout)
        if msg is not None:
            msg.timestamp = time.monotonic()
        return msg, False

    def shutdown(self) -> None:
        self._inner.shutdown()
        super().shutdown()


def test_stamps_in_another_clock_fall_back_to_the_processing_interval(make_rig):
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]),
                   wrap_bus=MonotonicStamps)
    policy = rig.bridge._policy
    cycles = rig.bridge.status().cycles
    assert rig.wait(lambda: rig.bridge.status().cycles > cycles + 40)
    with rig.bridge._lock:
        stamped, unstamped = policy.stamped_samples, policy.unstamped_samples
    assert stamped == 0 and unstamped > 40, (stamped, unstamped)
    assert not rig.bridge.status().latched_faults


def test_stamps_in_another_clock_are_reported_once_and_counted_in_the_status(make_rig):
    rig = make_rig(node_ids=(1,), params=bridge_params(names=NAMES[:1]),
                   wrap_bus=MonotonicStamps)
    cycles = rig.bridge.status().cycles
    assert rig.wait(lambda: rig.bridge.status().cycles > cycles + 80)
    status = rig.bridge.status()
    assert status.stamped_samples == 0 and status.unstamped_samples > 40, status
    warnings = [event for event in rig.bridge.diagnostics
                if event.level is DiagnosticLevel.WARN
                and "no usable reception timestamp" in event.message]
    assert len(warnings) == 1 and warnings[0].count == 1, warnings
    assert not status.latched_faults
