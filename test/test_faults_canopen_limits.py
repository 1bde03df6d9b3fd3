"""Open holes of the CAN bridge's target bounds, found in review and not fixed yet (each needs
a decision on which documented bound gives way). Marked strict xfail: each fails today, and
an XPASS (the hole closed) fails the run so that the marker is removed with the fix.

* Safe pretension ramps at ``can.safe_ramp_speed`` from the last target, while the force
  window (J-3 eq. (5), static term) moves with the drum at up to ``max_speed``: with the drum
  turning faster than the ramp, the target leaves the window at the last plausible drum angle
  (policy.py, SafePretensionPolicy.update_target: the safe-pretension branch, the step of the
  final assignment is the ramp's, and the result is not kept in the window).
* After an overrun of less than five periods the cycle thread runs the missed cycles back to
  back (cycle.py, Cycle._run_cycles), each moving every target a full max_speed step: up to
  five steps in a fraction of a period, several times max_speed in real time, though each
  step is within the per-cycle rate limit.
"""
from __future__ import annotations

import threading
from types import SimpleNamespace

import pytest

from reathm_winch_driver.canopen_bridge import cycle as cycle_module

from test_canopen_policy import F_MAX, F_MIN, MAX_SPEED, PERIOD, Harness


@pytest.mark.xfail(strict=True, reason="open: the safe-pretension ramp lags a drum turning "
                                       "faster than can.safe_ramp_speed (policy.update_target)")
@pytest.mark.parametrize("direction", [-1.0, 1.0])
def test_safe_pretension_keeps_the_force_window_while_the_drum_turns_fast(direction):
    """A fault latched while the cable turns the drum at 99 % of max_speed (20 rad/s, the
    safe ramp 5 rad/s), every drum sample plausible: every target sent keeps the spring force
    at the last plausible drum angle within [f_min, f_max]. Today the target lags the window:
    81 N > f_max = 50 N with the drum turning down within 0.6 s, below f_min turning up."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    rig.policy.latch("a fault")
    for _ in range(200):                     # settled at safe pretension
        rig.cycle()
    drum = drive.drum_reference
    forces = []
    for _ in range(120):
        drum += direction * 0.99 * MAX_SPEED * PERIOD
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, drum_angle=drum)
        rig.cycle()
        forces.append(rig.force("winch_1"))
    assert F_MIN - 1e-9 <= min(forces) and max(forces) <= F_MAX + 1e-9, (min(forces),
                                                                         max(forces))


class _FakeClock:
    def __init__(self):
        self.now = 50.0

    def __call__(self) -> float:
        return self.now


class _FakeEvent:
    def __init__(self, clock: _FakeClock):
        self._clock, self._set = clock, False

    def is_set(self) -> bool:
        return self._set

    def set(self) -> None:
        self._set = True

    def wait(self, delay: float) -> bool:
        self._clock.now += delay
        return self._set


@pytest.mark.xfail(strict=True, reason="open: the cycle catches up missed cycles back to back "
                                       "(cycle.Cycle._run_cycles)")
def test_the_cycle_does_not_send_missed_cycles_back_to_back(monkeypatch):
    """The cycle thread held up for 4 periods once: the cycles after it, each moving every
    target by up to a full max_speed step, stay at least half a period apart. Today the
    three missed ones run back to back: three steps in no time."""
    clock = _FakeClock()
    monkeypatch.setattr(cycle_module, "time", SimpleNamespace(monotonic=clock))
    calls: list[float] = []

    def cycle_once(_heartbeat_every: int) -> int:
        calls.append(clock.now)
        if len(calls) == 10:
            clock.now += 4 * PERIOD          # this cycle held up (GIL, scheduler, GC)
        if len(calls) >= 30:
            bridge._stop_cycle.set()
        return len(calls)

    def internal_error(error: Exception) -> None:
        raise error

    bridge = SimpleNamespace(
        config=SimpleNamespace(sync_period=PERIOD, master_heartbeat_period=0.0),
        _stop_cycle=_FakeEvent(clock), _cycle_callbacks=[], _lock=threading.RLock(),
        _overruns=0, _cycle_count=0, _cycle_once=cycle_once, _internal_error=internal_error)
    cycle_module.Cycle._run_cycles(bridge)
    gaps = [later - earlier for earlier, later in zip(calls, calls[1:])]
    assert min(gaps) >= 0.5 * PERIOD, [round(gap / PERIOD, 2) for gap in gaps]
