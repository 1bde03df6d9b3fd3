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
* With the target following the drum at max_speed, forged "plausible" drum frames drag the
  shaft as far while a feedback fault is latched. Tried and dropped: ramping the target at
  the safe ramp, then holding the window, while latched; both let the true spring force run
  away when the drum really turned (a shaft fault while the platform moves: 58 N at f_max
  50 N). Decided: safe pretension follows the drum, latched or not; the drag is accepted.
* A cycle held up between computing its targets and sending its SYNC sent that SYNC late and
  the next one at once: two full target steps 0 ms apart. Decided: the next slot is one
  period after the late SYNC's send time (cycle.py, Cycle._run_cycles, _sync_sent_time).
* A drum reference credited many SYNC periods at once (samples lost), or a burst of answers
  processed late, moved the force window further in one cycle than a rate-limited target can
  follow. Decided: the window is taken at the drum reference reached at no more than one
  max_speed step a cycle (policy.py, _window_drum), so a target in it can stay in it; while
  it catches up, the force at the new reference is what the drive can do.
"""
from __future__ import annotations

import threading
from types import SimpleNamespace

import pytest

import can

from reathm_winch_driver.canopen_bridge import CanopenBridge
from reathm_winch_driver.canopen_bridge import cycle as cycle_module
from reathm_winch_driver.canopen_bridge.policy import is_feedback_fault

from test_canopen_bridge import NAMES as BRIDGE_NAMES
from test_canopen_bridge import bridge_params
from reathm_winch_driver.feedforward import spring_force
from test_canopen_policy import (F_MAX, F_MIN, MAX_SPEED, OFFSET, PERIOD, SAFE, SAFE_RAMP,
                                 SCALE, STIFFNESS, Harness, safe_angle)

COUNT_FORCE = STIFFNESS * SCALE          # N, the spring force of one count of the shaft
MAX_STEP = round(MAX_SPEED * PERIOD / SCALE)     # counts, one max_speed step
RAMP_FORCE = STIFFNESS * SAFE_RAMP * PERIOD      # N, the safe ramp's force step per cycle
RAMP_STEP = round(SAFE_RAMP * PERIOD / SCALE)    # counts, one safe-ramp step


def _latch_a_feedback_fault(rig: Harness, drive) -> None:
    """A drum sample 100 rad off: refused, latched as a feedback fault (the Harness latches
    what the policy raises, as the bridge does)."""
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         drum_angle=drive.drum_reference + 100.0)
    assert rig.faults and rig.faults[0][1] == "implausible drum angle"
    assert rig.policy.latched_reason and rig.policy.feedback_fault_latched


def test_drum_frames_during_a_feedback_fault_are_followed_inside_the_window():
    """A feedback fault latched (an implausible drum sample), the target settled at safe
    pretension; then drum frames one max_speed step a SYNC further each (plausible), for
    0.5 s. The target follows them, one step a cycle at most, and the force at the drum
    reference stays at safe pretension: were they true, a held target would let the spring
    force run away (J-3 eq. (5)). The accepted cost: forged ones drag the shaft as far (10 rad
    in the 0.5 s). After recover() the drum is followed as before."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    _latch_a_feedback_fault(rig, drive)
    for _ in range(200):                     # settled at safe pretension
        rig.cycle()
    last = drive.target_counts
    for _ in range(100):
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         drum_angle=drive.drum_reference + MAX_SPEED * PERIOD)
        rig.cycle()
        assert abs(drive.target_counts - last) <= MAX_STEP
        last = drive.target_counts
        assert rig.force("winch_1") == pytest.approx(SAFE, abs=2 * COUNT_FORCE)
    assert rig.policy.feedback_fault_latched
    # recovered: the readings trusted again, the drum followed at max_speed
    rig.policy.clear_latch()
    assert not rig.policy.feedback_fault_latched
    for _ in range(500):                     # back to safe pretension at the drum reference
        rig.cycle()
    for _ in range(50):
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         drum_angle=drive.drum_reference
                                         + 0.99 * MAX_SPEED * PERIOD)
        rig.cycle()
        assert abs(rig.force("winch_1") - SAFE) <= COUNT_FORCE


def _stale_commands(rig: Harness) -> None:
    _follow(rig, {"winch_1": SAFE, "winch_2": SAFE})
    for _ in range(int(0.1 / PERIOD) + 2):   # no command for longer than the timeout
        rig.cycle()
    assert rig.policy.input_fault_reason.startswith("stale command")


@pytest.mark.parametrize("case", ["drive fault", "stale commands", "halt", "a stale force"])
def test_safe_pretension_without_a_feedback_fault_follows_the_drum_at_max_speed(case):
    """In the safe-pretension cases that leave the drum readings trusted (a drive fault or
    EMCY, stale commands, halt, a stale force TPDO alone), the target follows a drum turning
    at 99 % of max_speed and keeps safe pretension at it (J-3 eq. (7)), as it did."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    running = True
    if case == "drive fault":
        rig.policy.latch("winch_1: drive in FAULT", feedback=is_feedback_fault("cia402"))
    elif case == "stale commands":
        _stale_commands(rig)
    elif case == "halt":
        rig.policy.refuse()
        running = False
    else:
        rig.policy.latch("winch_1: stale force", feedback=is_feedback_fault("stale force F1"))
    assert not rig.policy.feedback_fault_latched
    for _ in range(200):
        rig.cycle(running)
    for _ in range(100):
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         drum_angle=drive.drum_reference
                                         + 0.99 * MAX_SPEED * PERIOD)
        assert not rig.cycle(running)
        assert abs(rig.force("winch_1") - SAFE) <= COUNT_FORCE


@pytest.mark.parametrize("kind, feedback", [
    ("implausible drum angle", True), ("implausible shaft angle", True),
    ("stale statusword/position of node 1", True), ("stale drum angle drum 1", True),
    ("stale force force 1", False), ("cia402", False), ("heartbeat 1", False),
    ("emcy 0x8611 1", False), ("nmt 1", False)])
def test_the_bridge_latches_refused_and_stale_readings_as_feedback_faults(kind, feedback):
    """The bridge's fault kinds: a refused shaft / drum sample and a stale position or drum
    TPDO are feedback faults (the drum no longer followed faster than the safe ramp), the
    others are not; the recovery clears it with the latch."""
    bus = can.Bus(interface="virtual", channel=f"limits-{kind}")
    try:
        bridge = CanopenBridge(bus, bridge_params(names=BRIDGE_NAMES[:1]))
        with bridge._lock:                   # as the callbacks and the cycle call it
            bridge._fault("winch_1", kind, f"a fault of kind {kind}")
        policy = bridge._policy
        assert policy.latched_reason and policy.feedback_fault_latched is feedback
        policy.clear_latch()
        assert not policy.feedback_fault_latched
    finally:
        bus.shutdown()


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

    def cycle_once(_heartbeat_every: int, _slot: float) -> int:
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


@pytest.mark.parametrize("held_up, overruns", [(4.0, 1), (1.9, 1), (0.5, 0), (8.0, 1)])
def test_a_cycle_held_up_before_its_sync_sends_the_next_one_a_period_later(monkeypatch,
                                                                          held_up, overruns):
    """A cycle held up between computing its targets and sending its SYNC (waiting for the
    lock the CAN callbacks hold, or the GIL), for 4 periods (1.9, 0.5, 8): its SYNC goes out
    late, and the next one goes out one period after it, not at once. Judged on the SYNC send
    times (each SYNC carries targets a full max_speed step on): no two closer than 0.9 of a
    period (they went out 0 periods apart), the one after the late SYNC exactly a period
    after it; a SYNC more than a period after its slot is an overrun, counted once."""
    clock = _FakeClock()
    monkeypatch.setattr(cycle_module, "time", SimpleNamespace(monotonic=clock))
    syncs: list[float] = []

    def cycle_once(_heartbeat_every: int, _slot: float) -> int:
        clock.now += 0.02 * PERIOD           # the targets
        if len(syncs) == 9:
            clock.now += held_up * PERIOD    # held up before the SYNC
        syncs.append(clock.now)              # the SYNC transmitted
        bridge._sync_sent_time = clock.now
        clock.now += 0.01 * PERIOD           # the heartbeat, the rest of the cycle
        if len(syncs) >= 30:
            bridge._stop_cycle.set()
        return len(syncs)

    def internal_error(error: Exception) -> None:
        raise error

    bridge = SimpleNamespace(
        config=SimpleNamespace(sync_period=PERIOD, master_heartbeat_period=0.0),
        _stop_cycle=_FakeEvent(clock), _cycle_callbacks=[], _lock=threading.RLock(),
        _overruns=0, _cycle_count=0, _cycle_once=cycle_once, _internal_error=internal_error,
        _sync_sent_time=None)
    cycle_module.Cycle._run_cycles(bridge)
    gaps = [(later - earlier) / PERIOD for earlier, later in zip(syncs, syncs[1:])]
    assert min(gaps) >= 0.9, [round(gap, 2) for gap in gaps]
    assert gaps[8] == pytest.approx(1.0 + held_up)      # the late SYNC
    assert gaps[9] == pytest.approx(1.0, abs=0.05)      # the next a period after it
    assert gaps[10:] == pytest.approx([1.0] * len(gaps[10:]), abs=0.05)
    assert bridge._overruns == overruns


def test_a_shaft_fault_while_the_drum_turns_keeps_the_force_window():
    """A feedback fault on the shaft signal (an implausible shaft sample) latched while the
    platform turns the drum at 2 rad/s, its samples plausible and taken: safe pretension
    follows the drum, so the spring force at it stays at safe pretension (a window held at
    the fault reached 58 N and rising at f_max 50 N in review)."""
    rig = Harness()
    drive = rig.drives["winch_1"]
    for _ in range(200):                     # safe pretension reached (waiting for commands)
        rig.cycle()
    assert not rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         shaft_counts=drive.shaft_reference + 10 ** 6)
    assert rig.policy.feedback_fault_latched
    for _ in range(600):                     # 3 s
        rig.cycle()
        assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                         drum_angle=drive.drum_reference + 2.0 * PERIOD)
        assert F_MIN <= rig.force("winch_1") <= F_MAX
    # One cycle behind the drum's newest sample: k x 2 rad/s x one period of lag.
    lag_force = STIFFNESS * 2.0 * PERIOD
    assert rig.force("winch_1") == pytest.approx(SAFE - lag_force, abs=2 * COUNT_FORCE)


def _force_at_the_window(rig: Harness, name: str) -> float:
    """The spring force the target asks for at the drum angle of the force window."""
    drive = rig.drives[name]
    return spring_force(rig.target(name), drive.window_drum_angle, STIFFNESS, OFFSET)


@pytest.mark.parametrize("credited_periods", [4, 12, 20])
def test_a_drum_reference_credited_many_periods_at_once_is_reached_at_max_speed(
        credited_periods):
    """A drum sample credited many SYNC periods at once (no sample in between): the drum
    reference moves up to 19.8 max_speed steps in one cycle, more than the 11.25 steps
    between safe pretension (10 N) and f_min (1 N) at 8 N/rad. The force window's drum angle
    follows it at one max_speed step a cycle, and so does the target: the force at the
    window's drum angle stays in [f_min, f_max] every cycle, and once the window has caught
    up the force at the drum reference is back at safe pretension. (While it catches up, the
    force at the new reference is what the drive can do: it cannot move faster.)"""
    rig = Harness()
    drive = rig.drives["winch_1"]
    rig.policy.latch("a fault")
    for _ in range(200):
        rig.cycle()
    for _ in range(credited_periods - 1):
        rig.cycle()                          # no drum sample in these
    jump = credited_periods * 0.99 * MAX_SPEED * PERIOD
    assert rig.policy.check_feedback(drive, rig.clock.now, rig.sync,
                                     drum_angle=drive.drum_reference + jump)
    for _ in range(credited_periods + 40):
        window_before, target_before = drive.window_drum_angle, drive.target_counts
        rig.cycle()
        assert abs(drive.window_drum_angle - window_before) <= MAX_SPEED * PERIOD + 1e-12
        assert abs(drive.target_counts - target_before) <= MAX_STEP
        assert F_MIN <= _force_at_the_window(rig, "winch_1") <= F_MAX
    assert drive.window_drum_angle == pytest.approx(drive.drum_reference)
    assert rig.force("winch_1") == pytest.approx(SAFE, abs=COUNT_FORCE)


def test_a_burst_of_answers_processed_late_moves_the_window_one_step_a_cycle():
    """The receive thread held up for 15 SYNC periods (less than the feedback timeout), then
    15 correctly stamped answers of a drum turning at 0.99 max_speed processed at once, again
    and again: each is plausible and taken, so the drum reference jumps 15 steps a burst,
    more than the 11.25 steps of margin below safe pretension; the window's drum angle, and
    the target with it, follow one step a cycle, and the force at it stays in [f_min, f_max]
    (a window taken at the drum reference itself left it: -2 N)."""
    from test_canopen_policy_stamps import StampedRig
    rig = StampedRig()
    drive = rig.drives["winch_1"]
    rig.policy.latch("a fault")

    def targets_of_this_sync() -> None:
        rig.policy.update_targets(rig.policy.update(True))

    for _ in range(200):
        rig.send_sync()
        targets_of_this_sync()
    drum = drive.drum_reference
    for _ in range(10):
        numbers = []
        for _ in range(15):                  # 15 SYNCs, no answer processed meanwhile
            numbers.append(rig.send_sync())
            targets_of_this_sync()
            assert F_MIN <= _force_at_the_window(rig, "winch_1") <= F_MAX
        for number in numbers:
            drum += 0.99 * MAX_SPEED * PERIOD
            assert rig.process(drive, stamp=rig.answer_stamp(number), drum_angle=drum)
    assert not rig.faults


def _drum_walk(rig: Harness, drive, per_sync: float, syncs: int, lost_every: int = 0) -> None:
    """The drum reported turning ``per_sync`` rad a SYNC, one sample a cycle (every
    ``lost_every``-th lost), the targets updated each cycle."""
    drum = drive.drum_reference
    for number in range(1, syncs + 1):
        rig.cycle()
        drum += per_sync
        if lost_every and number % lost_every == 0:
            continue
        rig.policy.check_feedback(drive, rig.clock.now, rig.sync, drum_angle=drum)


def test_an_honest_drum_at_max_speed_with_lost_samples_raises_no_lag_fault():
    """The window's drum angle keeps within one step of an honest drum, at 0.99 and 1.0 x
    max_speed with one TPDO lost every 20 SYNCs: no fault in 2 s."""
    for speed in (0.99, 1.0):
        rig = Harness()
        drive = rig.drives["winch_1"]
        rig.policy.latch("a fault")                  # safe pretension, following the drum
        for _ in range(200):                         # safe pretension reached at rest
            rig.cycle()
        _drum_walk(rig, drive, speed * MAX_SPEED * PERIOD, 400, lost_every=20)
        assert not rig.faults, (speed, rig.faults)
        assert F_MIN <= rig.force("winch_1") <= F_MAX


def test_a_drum_walk_creeping_beyond_max_speed_is_a_feedback_fault():
    """Each sample max_speed's step plus 0.9 of the resolution further (each plausible on its
    own): the window, moving at max_speed, falls further behind every cycle, and once it has
    lagged more than a step for longer than the feedback timeout the bridge latches a
    feedback fault naming the cause."""
    from test_canopen_policy import DRUM_SCALE
    rig = Harness()
    drive = rig.drives["winch_1"]
    rig.policy.latch("a fault")
    _drum_walk(rig, drive, MAX_SPEED * PERIOD + 0.9 * 2 * DRUM_SCALE, 200)
    kinds = [kind for name, kind, _ in rig.faults if name == "winch_1"]
    assert "implausible drum angle" in kinds, rig.faults
    message = next(m for _, kind, m in rig.faults if kind == "implausible drum angle")
    assert "faster than the drive can" in message
    assert len(kinds) == 1                           # reported once an episode



def _cycle_harness(clock: _FakeClock, cycle_once, master_heartbeat_period: float
                   ) -> SimpleNamespace:
    """What Cycle._run_cycles needs of a bridge, on ``clock``, with ``cycle_once`` as the
    cycle's body; an internal error is raised, not reported."""
    def internal_error(error: Exception) -> None:
        raise error

    return SimpleNamespace(
        config=SimpleNamespace(sync_period=PERIOD,
                               master_heartbeat_period=master_heartbeat_period),
        _stop_cycle=_FakeEvent(clock), _cycle_callbacks=[], _lock=threading.RLock(),
        _overruns=0, _cycle_count=0, _cycle_once=cycle_once, _internal_error=internal_error,
        _sync_sent_time=None)


@pytest.mark.parametrize("cycle_takes", [0.2, 3.0, 7.5])
def test_the_bridge_heartbeat_keeps_time_when_the_cycles_are_slow(monkeypatch, cycle_takes):
    """The bridge's heartbeat goes out every master_heartbeat_period of time whatever the
    cycles' pace: cycles that take 3 (7.5) periods each (a loaded machine, slots skipped)
    still send it every 0.1 s, never 20 cycles = 0.3 s (0.75 s) apart, which the drives'
    consumer (0.35 s) would take for a lost master; at an on-time pace, every 20th cycle."""
    clock = _FakeClock()
    monkeypatch.setattr(cycle_module, "time", SimpleNamespace(monotonic=clock))
    heartbeats: list[float] = []
    calls = [0]
    start = clock.now

    def cycle_once(heartbeat_due: bool, _slot: float) -> int:
        calls[0] += 1
        if heartbeat_due:
            heartbeats.append(clock.now)
        clock.now += cycle_takes * PERIOD
        if clock.now > start + 3.0:
            bridge._stop_cycle.set()
        return calls[0]

    bridge = _cycle_harness(clock, cycle_once, master_heartbeat_period=0.1)
    cycle_module.Cycle._run_cycles(bridge)
    gaps = [later - earlier for earlier, later in zip(heartbeats, heartbeats[1:])]
    assert heartbeats[0] == start and len(gaps) >= 25
    # Never more than one cycle's length late, never early by more than a tenth of a period.
    assert max(gaps) <= 0.1 + max(cycle_takes, 1.0) * PERIOD + 1e-9, gaps
    assert min(gaps) >= 0.1 - 0.1 * PERIOD - 1e-9, gaps
