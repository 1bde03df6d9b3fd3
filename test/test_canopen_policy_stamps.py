"""The plausibility check of the CAN bridge's policy with TPDOs labelled by their reception
stamps (python-can's Message.timestamp) against the send times of the SYNCs: answers the
bridge processes late keep the SYNC intervals they arrived in, a SYNC sent late credits the
time it was late, a genuine jump is latched, frames without a usable stamp fall back to the
interval they are processed in, and forged frames walk the reference no faster than before.
A fake monotonic clock and a fake frame clock (the wall clock python-can stamps with), no
threads, no bus."""
from __future__ import annotations

import math
import random

import pytest

from reathm_winch_driver.canopen_bridge import DiagnosticLevel
from reathm_winch_driver.canopen_bridge.policy import UNSTAMPED_WARN_AFTER, SentSyncs

from test_canopen_policy import DRUM_SCALE, FEEDBACK_TIMEOUT, MAX_SPEED, PERIOD, SCALE, Harness

WALL = 1.7e9                 # s, the frame clock (time.time()) minus the monotonic clock
ANSWER_DELAY = 3e-4          # s, from a SYNC's send time to its answer's reception stamp
STEP = int(MAX_SPEED * PERIOD / SCALE)   # counts the shaft moves in one SYNC period
DRUM_STEP = MAX_SPEED * PERIOD           # rad the drum turns in one SYNC period
#: signal -> (its WinchRecord reference, the check_feedback keyword, one step, resolution)
SIGNALS = {"shaft angle": ("shaft_reference", "shaft_counts", STEP, 2),
           "drum angle": ("drum_reference", "drum_angle", DRUM_STEP, 2 * DRUM_SCALE)}


class StampedRig(Harness):
    """The policy with a frame clock; the cycle's SYNCs sent on demand, their send times
    recorded as the bridge does (right before the SYNC goes out)."""

    def __init__(self):
        self.wall_offset = WALL
        super().__init__(frame_clock=lambda: self.clock.now + self.wall_offset)
        self.sent_at: dict[int, float] = {}      # SYNC number -> frame-clock send time
        self.last_sent = self.clock.now          # monotonic send time of the last SYNC

    def send_sync(self, periods: float = 1.0) -> int:
        """The next SYNC, ``periods`` after the previous one; its number. Then the time
        moves on until the drives' answers are received."""
        self.last_sent += periods * PERIOD
        self.clock.now = max(self.clock.now, self.last_sent)
        self.sync += 1
        self.policy.sync_sent(self.sync)
        self.sent_at[self.sync] = self.clock.now + self.wall_offset
        self.clock.now += ANSWER_DELAY + 1e-6
        return self.sync

    def answer_stamp(self, number: int) -> float:
        """The reception stamp of the drive's answer to SYNC ``number``."""
        return self.sent_at[number] + ANSWER_DELAY

    def process(self, drive, *, stamp: float | None, latching: bool = True, **sample) -> bool:
        """The bridge processes a TPDO stamped ``stamp`` now, in interval ``self.sync``."""
        self.clock.now += 1e-6
        return self.policy.check_feedback(drive, self.clock.now, self.sync, frame_time=stamp,
                                          latching=latching, **sample)


def sample_of(drive, signal: str, steps: float) -> dict:
    """A sample ``steps`` SYNC periods' worth of motion from the drive's bring-up reading."""
    if signal == "shaft angle":
        return {"shaft_counts": drive.start_shaft + int(round(steps * STEP))}
    return {"drum_angle": drive.start_drum + steps * DRUM_STEP}


def make_rig() -> tuple[StampedRig, object]:
    rig = StampedRig()
    drive = rig.drives["winch_1"]
    drive.start_shaft, drive.start_drum = drive.shaft_reference, drive.drum_reference
    return rig, drive


# ====================================================================== late processing
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_answers_processed_two_and_three_intervals_late_are_taken(signal):
    """The drive moves one step per SYNC; its answers to SYNCs 1-5 are processed in
    intervals 3, 4, 4, 4, 5 (the bridge's process held up: 2, 2, 1, 0, 0 intervals late).
    Labelled by reception they are one SYNC apart and each is taken. Labelled by the interval
    they are processed in (no stamps: known limit (a)), the answer to 5 is refused."""
    for stamped in (True, False):
        rig, drive = make_rig()
        results = []
        for _ in range(3):
            rig.send_sync()
        results.append(rig.process(drive, stamp=rig.answer_stamp(1) if stamped else None,
                                   latching=False, **sample_of(drive, signal, 1)))
        rig.send_sync()
        for number in (2, 3, 4):
            results.append(rig.process(drive,
                                       stamp=rig.answer_stamp(number) if stamped else None,
                                       latching=False, **sample_of(drive, signal, number)))
        rig.send_sync()
        results.append(rig.process(drive, stamp=rig.answer_stamp(5) if stamped else None,
                                   latching=False, **sample_of(drive, signal, 5)))
        if stamped:
            assert results == [True] * 5
            assert rig.policy.dropped_samples == 0 and rig.policy.implausible_samples == 0
            assert rig.policy.stamped_samples == 5 and rig.policy.unstamped_samples == 0
            assert not drive.implausible and not rig.faults
        else:
            assert results == [True, True, False, False, False]   # dropped, dropped, refused
            assert signal in drive.implausible


def test_answers_processed_three_intervals_late_in_one_bunch_are_each_taken():
    rig, drive = make_rig()
    for _ in range(4):
        rig.send_sync()
    # the answers to SYNCs 1-4, processed together in interval 4, then 5 and 6 on time
    for number in (1, 2, 3, 4):
        assert rig.process(drive, stamp=rig.answer_stamp(number),
                           **sample_of(drive, "shaft angle", number)), number
    for number in (5, 6):
        rig.send_sync()
        assert rig.process(drive, stamp=rig.answer_stamp(number),
                           **sample_of(drive, "shaft angle", number)), number
    assert drive.shaft_reference_sync == 6
    assert rig.policy.dropped_samples == 0 and not rig.faults


# ====================================================================== overruns
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_a_sync_sent_late_credits_the_time_the_drive_had(signal):
    """SYNCs 1-3 on time, one step each; SYNC 4 sent 3 periods late (the cycle held up): the
    drive catching up its following error (or the drum turned by the cable) is 3.9 steps on,
    plausible; 4.5 steps are more than max_speed allows in 4 periods: refused and latched.
    (The cycle skips the missed slots, so SYNC 4 is the only SYNC after the hold-up: its time
    is the drive's credit.) SYNCs 0.1 periods apart (the cycle no longer catches up like this,
    a bus may still bunch them) are credited one SYNC each (the count)."""
    rig, drive = make_rig()
    for number in (1, 2, 3):
        rig.send_sync()
        assert rig.process(drive, stamp=rig.answer_stamp(number),
                           **sample_of(drive, signal, number))
    rig.send_sync(periods=4.0)
    assert rig.process(drive, stamp=rig.answer_stamp(4), **sample_of(drive, signal, 3 + 3.9))
    for k, number in enumerate((5, 6, 7), start=1):
        rig.send_sync(periods=0.1)
        assert rig.process(drive, stamp=rig.answer_stamp(number),
                           **sample_of(drive, signal, 3 + 3.9 + k)), number
    assert not rig.faults
    # the same overrun with a jump beyond what its time allows
    rig, drive = make_rig()
    for number in (1, 2, 3):
        rig.send_sync()
        assert rig.process(drive, stamp=rig.answer_stamp(number),
                           **sample_of(drive, signal, number))
    rig.send_sync(periods=4.0)
    assert not rig.process(drive, stamp=rig.answer_stamp(4), source="node 1",
                           **sample_of(drive, signal, 3 + 4.5))
    assert rig.faults and rig.faults[0][:2] == ("winch_1", f"implausible {signal}")
    assert "(4 SYNC periods)" in rig.faults[0][2]


def test_the_credit_of_a_sync_sent_late_is_capped_by_the_feedback_timeout():
    rig, drive = make_rig()
    most = FEEDBACK_TIMEOUT / PERIOD
    rig.send_sync()
    assert rig.process(drive, stamp=rig.answer_stamp(1), **sample_of(drive, "shaft angle", 0))
    rig.send_sync(periods=10 * most)
    assert not rig.process(drive, stamp=rig.answer_stamp(2), latching=False,
                           **sample_of(drive, "shaft angle", 1.1 * most))
    assert rig.process(drive, stamp=rig.answer_stamp(2),
                       **sample_of(drive, "shaft angle", 0.9 * most))


# ====================================================================== genuine jumps
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_a_genuine_jump_is_latched_though_processed_late(signal):
    """Answers to SYNCs 1 and 2 processed in interval 4: the second 1.5 steps from the first
    is a jump (one SYNC between them), latched. By the interval it is processed in, it would
    have been credited three SYNCs and taken."""
    rig, drive = make_rig()
    rig.send_sync()
    assert rig.process(drive, stamp=rig.answer_stamp(1), **sample_of(drive, signal, 1))
    for _ in range(3):
        rig.send_sync()
    assert not rig.process(drive, stamp=rig.answer_stamp(2), source="node 1",
                           **sample_of(drive, signal, 2.5))
    assert rig.faults and rig.faults[0][:2] == ("winch_1", f"implausible {signal}")
    assert signal in drive.implausible
    reference = drive.shaft_reference if signal == "shaft angle" else drive.drum_reference
    assert reference == sample_of(drive, signal, 1)[
        "shaft_counts" if signal == "shaft angle" else "drum_angle"]
    # unstamped, the same frame would have been taken (3 SYNCs of credit)
    rig, drive = make_rig()
    rig.send_sync()
    assert rig.process(drive, stamp=None, **sample_of(drive, signal, 1))
    for _ in range(3):
        rig.send_sync()
    assert rig.process(drive, stamp=None, **sample_of(drive, signal, 2.5))


# ====================================================================== no usable stamp
@pytest.mark.parametrize("stamp", ["none", "zero", "nan", "inf", "negative", "monotonic",
                                   "future", "before the kept SYNCs", "before a clock step"])
def test_a_frame_without_a_usable_stamp_is_labelled_by_its_processing_interval(stamp):
    """The answers to SYNCs 1-3 processed together in interval 3 with a stamp that cannot be
    placed among the SYNCs sent: labelled by the interval they are processed in, as without
    stamps: the first is taken, the two that moved are dropped as repeats."""
    rig, drive = make_rig()
    for _ in range(3 * rig.policy.sent_syncs.kept if stamp == "before the kept SYNCs" else 3):
        rig.send_sync()
    early = rig.answer_stamp(1)
    if stamp == "before a clock step":
        rig.wall_offset -= 0.5 * PERIOD              # NTP stepped the wall clock back
        rig.send_sync()
    value = {"none": None, "zero": 0.0, "nan": math.nan, "inf": math.inf, "negative": -1.0,
             "monotonic": rig.clock.now - 1.0,       # an interface stamping in another clock
             "future": rig.clock.now + WALL + 1.0}.get(stamp, early)
    results = [rig.process(drive, stamp=value, **sample_of(drive, "shaft angle", k))
               for k in (1, 2, 3)]
    assert results == [True, False, False]
    assert rig.policy.dropped_samples == 2 and not rig.faults
    assert rig.policy.unstamped_samples == 3 and rig.policy.stamped_samples == 0


def test_after_a_clock_step_the_stamps_of_later_frames_are_used_again():
    rig, drive = make_rig()
    rig.send_sync()
    rig.wall_offset += 3.0                           # NTP stepped the wall clock forward
    for _ in range(3):
        rig.send_sync()
    for number in (3, 4):                            # processed in interval 4, stamped
        assert rig.process(drive, stamp=rig.answer_stamp(number),
                           **sample_of(drive, "shaft angle", number)), number
    assert rig.policy.stamped_samples == 2 and rig.policy.dropped_samples == 0


def test_every_sample_falling_back_to_its_processing_interval_is_reported_once():
    """No frame with a usable stamp (an interface stamping in another clock): after
    UNSTAMPED_WARN_AFTER samples a WARN, once; none while the stamps work, and none after one
    stamped sample (only some frames fell back: a clock step, the first answers)."""
    def warnings(rig):
        return [event for event in rig.events if event[0] is DiagnosticLevel.WARN
                and "no usable reception timestamp" in event[2]]

    for first_stamped in (False, True):
        for usable in (False, True):
            rig, drive = make_rig()
            for k in range(3 * UNSTAMPED_WARN_AFTER):
                number = rig.send_sync()
                stamp = rig.answer_stamp(number) if usable or (first_stamped and k == 0) \
                    else rig.clock.now - 1.0          # the monotonic clock's time base
                assert rig.process(drive, stamp=stamp, **sample_of(drive, "shaft angle", k))
            if usable or first_stamped:
                assert not warnings(rig)
            else:
                assert len(warnings(rig)) == 1, warnings(rig)
                assert rig.policy.unstamped_samples == 3 * UNSTAMPED_WARN_AFTER
            assert not rig.faults
    # a new session reports it again
    rig.policy.reset()
    assert not rig.policy.unstamped_reported and rig.policy.unstamped_samples == 0


def test_a_stamp_out_of_order_counts_as_the_references_interval():
    """A frame stamped before the reference's interval (the frame clock stepped, or the
    reference was labelled by its processing interval) buys no credit: judged as a second
    sample in the reference's interval, dropped when it moved."""
    rig, drive = make_rig()
    for _ in range(3):
        rig.send_sync()
    assert rig.process(drive, stamp=None, **sample_of(drive, "shaft angle", 1))   # interval 3
    assert not rig.process(drive, stamp=rig.answer_stamp(1),
                           **sample_of(drive, "shaft angle", 2))
    assert rig.policy.dropped_samples == 1 and drive.shaft_reference_sync == 3
    assert not rig.faults


# ====================================================================== forged frames
def forged_walk(stamped: bool, syncs: int = 60, seed: int | None = None, *,
                signal: str = "shaft angle", creep: int = 0) -> tuple[float, float]:
    """An attacker that sends frames at any time (so with any stamp it likes, earlier SYNCs'
    and a future one included, and none), many per SYNC interval, trying to walk the shaft
    (or drum) reference away while the true shaft (drum) stands still. Greedy: in every
    interval the largest jump that is taken, then ``creep`` frames each just within the
    resolution further, then moved repeats to age the reference; or (``seed``) random ones.
    Returns (walked, the most allowed: two steps per SYNC plus one, and twice the resolution
    per SYNC), in counts (rad for the drum)."""
    rig, drive = make_rig()
    rng = random.Random(seed)
    field, keyword, step, resolution = SIGNALS[signal]
    start = getattr(drive, field)

    def forge(stamp, value) -> bool:
        if signal == "shaft angle":
            value = int(round(value))
        return rig.process(drive, stamp=stamp, latching=False, **{keyword: value})

    def stamp_choices(number: int) -> list[float | None]:
        if not stamped:
            return [None]
        old = [rig.answer_stamp(max(1, number - back)) for back in (1, 2, 5)]
        return [rig.answer_stamp(number), *old, rig.clock.now + WALL + 1.0, 0.0, None]

    for _ in range(syncs):
        number = rig.send_sync()
        choices = stamp_choices(number)
        if seed is None:
            for eighths in range(40, 0, -1):             # the largest jump that is taken
                if forge(choices[0], getattr(drive, field) + eighths * step / 8):
                    break
            for k in range(creep):                       # just within the resolution
                forge(choices[k % len(choices)], getattr(drive, field) + 0.999 * resolution)
            for stamp in choices * 3:                    # moved repeats: age the reference
                forge(stamp, getattr(drive, field) + step)
        else:
            for _ in range(rng.randrange(1, 12)):
                moved = rng.uniform(-step, 4 * step) if rng.random() < 0.7 else \
                    rng.uniform(-resolution, resolution)
                forge(rng.choice(choices), getattr(drive, field) + moved)
    return getattr(drive, field) - start, (2 * syncs + 1) * step + 2 * resolution * syncs


@pytest.mark.parametrize("signal, creep", [("shaft angle", 0), ("drum angle", 0),
                                           ("shaft angle", 40), ("drum angle", 40)])
def test_a_forged_walk_is_bounded_as_without_stamps(signal, creep):
    """Known limit (c): two steps per SYNC at most, stamps or not; the stamps add nothing;
    for the drum reference as for the shaft's, and with frames creeping just within the
    resolution in between (forty an interval: they walked it 0.8 steps a SYNC further)."""
    walked_stamped, most = forged_walk(stamped=True, signal=signal, creep=creep)
    walked_unstamped, _ = forged_walk(stamped=False, signal=signal, creep=creep)
    step, resolution = SIGNALS[signal][2:]
    assert walked_stamped <= most and walked_unstamped <= most, (walked_stamped,
                                                                 walked_unstamped, most)
    assert walked_stamped <= walked_unstamped + resolution
    assert walked_unstamped > 1.5 * 60 * step        # the attack does reach the bound


@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
@pytest.mark.parametrize("seed", range(5))
def test_a_random_forged_walk_is_bounded(seed, signal):
    walked, most = forged_walk(stamped=True, seed=seed, signal=signal)
    assert abs(walked) <= most


@pytest.mark.parametrize("stamped", [True, False])
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_within_one_sync_interval_the_reference_moves_at_most_its_resolution(signal, stamped):
    """Every SYNC interval a frame one full step on (plausible), then 40 frames each just
    within the resolution of the reference: they are taken (the reading is fresh) but the
    reference stays the interval's first value, so the walk is one step a SYNC, no more
    (each creeping frame used to become the reference: 1.8 times max_speed, no fault)."""
    rig, drive = make_rig()
    field, keyword, step, resolution = SIGNALS[signal]
    start = getattr(drive, field)
    for _ in range(50):
        number = rig.send_sync()
        stamp = rig.answer_stamp(number) if stamped else None
        first = getattr(drive, field) + step
        assert rig.process(drive, stamp=stamp, latching=False, **{keyword: first})
        for k in range(40):
            creeping = first + (k + 1) * 0.999 * resolution     # each within the last
            if signal == "shaft angle":
                creeping = int(round(creeping))
            took = rig.process(drive, stamp=stamp, latching=False, **{keyword: creeping})
            assert getattr(drive, field) == first
            assert took is (abs(creeping - first) <= resolution)
    walked = getattr(drive, field) - start
    assert walked == pytest.approx(50 * step, abs=resolution), walked / (50 * step)
    assert not rig.faults


# ====================================================================== the SYNC record
def test_sent_syncs_label_by_stamp_and_measure_in_monotonic_time():
    now = {"mono": 10.0, "wall": WALL + 10.0}
    sent = SentSyncs(PERIOD, kept=4, frame_clock=lambda: now["wall"],
                     clock=lambda: now["mono"])
    assert sent.answered(WALL + 10.0, 5) is None                # nothing recorded
    for number in range(1, 5):
        now["mono"] += PERIOD
        now["wall"] += PERIOD
        sent.record(number)
    assert sent.answered(WALL + 10.0 + 2.5 * PERIOD, 9) == 2
    assert sent.answered(WALL + 10.0 + 2.5 * PERIOD, 1) == 1    # never above processing
    assert sent.answered(WALL + 10.0 + 0.5 * PERIOD, 9) is None  # before the first kept
    assert sent.periods_between(1, 4) == pytest.approx(3.0)
    assert sent.periods_between(0, 4) is None and sent.periods_between(4, 4) is None
    # the wall clock steps back a second: stamps before the step are not used any more, and
    # the monotonic time between SYNCs is not disturbed
    now["mono"] += 2 * PERIOD
    now["wall"] += 2 * PERIOD - 1.0
    sent.record(5)
    assert sent.answered(WALL + 10.0 + 3.5 * PERIOD, 9) is None
    assert sent.answered(now["wall"] + 1e-4, 9) == 5
    assert sent.periods_between(4, 5) == pytest.approx(2.0)
    # only the last ``kept`` SYNCs are kept (at most twice as many)
    for number in range(6, 30):
        now["mono"] += PERIOD
        now["wall"] += PERIOD
        sent.record(number)
    assert sent.periods_between(5, 29) is None and sent.periods_between(26, 29) == \
        pytest.approx(3.0)
    # a new count starts a new record
    sent.record(1)
    assert sent.periods_between(26, 29) is None and sent.answered(now["wall"], 9) == 1


def test_a_new_session_does_not_credit_the_pause_since_the_last_one():
    """stop() and start(): the SYNC before the pause is forgotten with the session, so the
    first answer after the new bring-up reading is credited the SYNCs since, not the pause."""
    rig, drive = make_rig()
    rig.send_sync()
    rig.policy.reset()
    rig.policy.start_from(drive, drive.start_shaft, drive.start_drum, rig.sync)
    rig.send_sync(periods=1000.0)
    assert not rig.process(drive, stamp=rig.answer_stamp(2), latching=False,
                           **sample_of(drive, "shaft angle", 2))
    assert rig.process(drive, stamp=rig.answer_stamp(2), **sample_of(drive, "shaft angle", 1))

