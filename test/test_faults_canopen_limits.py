"""Holes of the CAN bridge's target bounds found in review, closed (each needed a decision on
which documented bound gives way); the tests keep them closed.

* Safe pretension used to ramp the target at ``can.safe_ramp_speed`` from the last target,
  while the force window (J-3 eq. (5), static term) moves with the drum at up to
  ``max_speed``: with the drum turning faster than the ramp, the target left the window at the
  last plausible drum angle. Decided: the ramp applies to the spring deflection theta_s -
  theta_w, the target follows the drum, the step stays capped at one max_speed step
  (policy.py, SafePretensionPolicy._safe_pretension_target).
* After an overrun of less than five periods the cycle thread ran the missed cycles back to
  back, each moving every target a full max_speed step: several steps in a fraction of a
  period. Decided: a late cycle skips the missed SYNC slots (cycle.py, Cycle._run_cycles).
* After a drum reference credited several SYNC periods at once, a safe-pretension target cut
  short by the step cap took its lag as a new spring deflection and came back only at the
  safe ramp. Decided: the lag is kept (``target_drum_angle``), the target chases the drum at
  one max_speed step a cycle.

Open (strict xfail below): a credited drum jump larger than the window's margin in max_speed
steps cannot be followed inside the window by a rate-limited target.
"""
from __future__ import annotations

import threading
from types import SimpleNamespace

import pytest

from reathm_winch_driver.canopen_bridge import cycle as cycle_module

from test_canopen_policy import (F_MAX, F_MIN, MAX_SPEED, PERIOD, SAFE, SAFE_RAMP, SCALE,
                                 STIFFNESS, Harness, safe_angle)

COUNT_FORCE = STIFFNESS * SCALE          # N, the spring force of one count of the shaft
MAX_STEP = round(MAX_SPEED * PERIOD / SCALE)     # counts, one max_speed step
RAMP_FORCE = STIFFNESS * SAFE_RAMP * PERIOD      # N, the safe ramp's force step per cycle


@pytest.mark.parametrize("direction", [-1.0, 1.0])
def test_safe_pretension_keeps_the_force_window_while_the_drum_turns_fast(direction):
    """A fault latched while the cable turns the drum at 99 % of max_speed (20 rad/s, the
    safe ramp 5 rad/s), every drum sample plausible: every target sent keeps the spring force
    at the last plausible drum angle within [f_min, f_max], in fact at safe pretension (the
    target follows the drum), each step within one max_speed step. A target ramping at the
    safe ramp alone lagged the window: 81 N > f_max = 50 N with the drum turning down within
    0.6 s, below f_min turning up."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    rig.policy.latch("a fault")
    for _ in range(200):                     # settled at safe pretension
        rig.cycle()
    drum = drive.drum_reference
    forces, last = [], drive.target_counts
    for _ in range(120):
        drum += direction * 0.99 * MAX_SPEED * PERIOD
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, drum_angle=drum)
        rig.cycle()
        forces.append(rig.force("winch_1"))
        assert abs(drive.target_counts - last) <= MAX_STEP
        last = drive.target_counts
    assert F_MIN - 1e-9 <= min(forces) and max(forces) <= F_MAX + 1e-9, (min(forces),
                                                                         max(forces))
    assert max(abs(force - SAFE) for force in forces) <= COUNT_FORCE


def _follow(rig: Harness, forces: dict[str, float], cycles: int = 200) -> None:
    """Follow commands asking these spring forces at the drums (J-3 eq. (7)), until there."""
    commands = {name: safe_angle(drive.drum_reference) + (forces[name] - SAFE) / STIFFNESS
                for name, drive in rig.drives.items()}
    for _ in range(cycles):
        assert rig.policy.accept_commands(commands, running=True)
        assert rig.cycle()
    for name, force in forces.items():
        assert abs(rig.force(name) - force) <= COUNT_FORCE


@pytest.mark.parametrize("start_force", [45.0, 2.0])      # N, above and below safe pretension
@pytest.mark.parametrize("direction", [-1.0, 1.0])
def test_the_force_ramps_to_safe_pretension_while_the_drum_turns_fast(direction, start_force):
    """Following a force near either end of the window when a fault latches, the drum turned
    by the cable either way at half max_speed (twice the safe ramp): the force (the spring
    deflection) ramps to safe pretension at the safe ramp, monotonically, each cycle's force
    step within k_theta_r safe_ramp_speed sync_period (J-3 eq. (5)), and stays there. (With
    the drum at nearly max_speed the way the ramp goes, the rate limit leaves the ramp only
    what is left of a max_speed step: the force stays in the window, it ramps slower.)"""
    rig = Harness()
    drive = rig.drives["winch_1"]
    _follow(rig, {"winch_1": start_force, "winch_2": SAFE})
    rig.policy.latch("a fault")
    drum, force = drive.drum_reference, rig.force("winch_1")
    cycles = int(abs(start_force - SAFE) / RAMP_FORCE) + 2
    for _ in range(cycles + 40):
        drum += direction * 0.5 * MAX_SPEED * PERIOD
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, drum_angle=drum)
        assert not rig.cycle()
        previous, force = force, rig.force("winch_1")
        assert abs(force - previous) <= RAMP_FORCE + 2 * COUNT_FORCE, (previous, force)
        assert abs(force - SAFE) <= abs(previous - SAFE) + COUNT_FORCE   # towards it only
        assert F_MIN <= force <= F_MAX
    assert abs(force - SAFE) <= COUNT_FORCE


def test_safe_pretension_at_a_drum_at_rest_ramps_as_before():
    """The drum at rest: the deflection ramp is the old target ramp, a safe-ramp step per
    cycle from the last target to the safe angle (J-3 eq. (7)) and no overshoot, cycle by
    cycle the same targets."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    config = drive.config
    _follow(rig, {"winch_1": 45.0, "winch_2": SAFE})
    rig.policy.latch("a fault")
    safe = config.counts_from_shaft_angle(safe_angle(drive.drum_reference))
    ramp = config.counts_step(SAFE_RAMP, PERIOD)
    expected = drive.target_counts
    for _ in range(300):
        expected += min(ramp, max(-ramp, safe - expected))     # the ramp of the target alone
        rig.cycle()
        assert drive.target_counts == expected
    assert expected == safe


def test_a_drum_jump_of_several_periods_moves_the_target_one_max_speed_step_a_cycle():
    """A drum sample after 4 SYNC periods without one is credited the 4 periods and taken:
    the window jumped 3.96 max_speed steps. The target follows at one step per cycle (the
    rate limit stays the last bound) and keeps chasing the drum at that rate until it has
    caught up (the lag is not taken as a new spring deflection): the force dips within the
    window for those cycles only, and is back at safe pretension after them."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    rig.policy.latch("a fault")
    for _ in range(200):
        rig.cycle()
    for _ in range(3):
        rig.cycle()                          # no drum sample in these
    drum = drive.drum_reference + 4 * 0.99 * MAX_SPEED * PERIOD
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, drum_angle=drum)
    last, moved = drive.target_counts, []
    for _ in range(20):
        rig.cycle()
        moved.append(drive.target_counts - last)
        last = drive.target_counts
        assert F_MIN <= rig.force("winch_1") <= F_MAX
    assert moved[0] == MAX_STEP                          # 2.96 steps behind the drum
    assert max(moved) <= MAX_STEP                        # never more than one step a cycle
    assert sum(moved[:4]) == pytest.approx(3.96 * MAX_STEP, abs=2)   # caught up in 4 cycles
    assert moved[4:] == [0] * 16                         # and holds there
    assert rig.force("winch_1") == pytest.approx(SAFE, abs=COUNT_FORCE)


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


@pytest.mark.parametrize("held_up, overruns", [(4.0, 1), (1.9, 0), (8.0, 1)])
def test_the_cycle_does_not_send_missed_cycles_back_to_back(monkeypatch, held_up, overruns):
    """The cycle thread held up once, for 4 periods (1.9: less than a slot missed, 8: more
    than the old re-anchoring threshold of 5): the cycles after it, each moving every target
    by up to a full max_speed step, stay at least half a period apart (the missed ones used
    to run back to back: several steps in no time; after 1.9 periods the one after came 0.1
    periods late). The missed slots are skipped; an overrun (a cycle starting more than a
    period late) is counted once."""
    clock = _FakeClock()
    monkeypatch.setattr(cycle_module, "time", SimpleNamespace(monotonic=clock))
    calls: list[float] = []

    def cycle_once(_heartbeat_every: int) -> int:
        calls.append(clock.now)
        if len(calls) == 10:
            clock.now += held_up * PERIOD    # this cycle held up (GIL, scheduler, GC)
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
    assert gaps[9] == pytest.approx(held_up * PERIOD)   # the next cycle right after it
    assert bridge._overruns == overruns


@pytest.mark.xfail(strict=True, reason=(
    "open: a drum reference credited more SYNC periods at once than the force window's margin "
    "spans in max_speed steps cannot be followed inside the window by a rate-limited target; "
    "which bound gives way (the credit, or a latched fault) is not decided yet"))
def test_a_drum_jump_beyond_the_window_margin_keeps_the_force_window():
    """A drum sample credited 20 SYNC periods at once (no sample in between): the window
    moves 19.8 max_speed steps, more than the 11.25 steps between safe pretension (10 N) and
    f_min (1 N) at 8 N/rad. The target chases at one step per cycle (kept lag), so the force
    at the drum reference leaves [f_min, f_max] for the cycles it needs to catch up."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    rig.policy.latch("a fault")
    for _ in range(200):
        rig.cycle()
    for _ in range(19):
        rig.cycle()                          # no drum sample in these
    drum = drive.drum_reference + 20 * 0.99 * MAX_SPEED * PERIOD
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync, drum_angle=drum)
    forces = []
    for _ in range(40):
        rig.cycle()
        forces.append(rig.force("winch_1"))
    assert F_MIN <= min(forces) and max(forces) <= F_MAX, (min(forces), max(forces))
