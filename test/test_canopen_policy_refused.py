"""The CAN bridge's policy after a refused sample: a reading that jumps and stays off is never
taken as the reference, however many SYNCs pass and however late they are sent, while the
drum is still followed after a glitch. The loaded timing of the bridge (its cycle thread held
up: SYNCs sent late, each crediting the time it was late) is reproduced by the send times
recorded for each SYNC, on a fake clock; no threads, no bus, no load.

Found as a flaky test (test_faults_canopen.py, test_drum_reading_that_stays_off_...): the drum
encoder jumped +5 rad and stayed; every sample was refused and latched, but the reference's
motion credit kept growing with every SYNC of the refusal (by count, and by time when SYNCs
went out late), so after 50 SYNC periods (250 ms at 20 rad/s) the same reading counted as
plausible: it became the reference, its mark was cleared (recover() allowed again) and safe
pretension dragged the shaft after it at max_speed (1.9 rad by the test's check on a loaded
machine, 5 rad in all). Two more ways in were found on the loaded machine while fixing it,
also kept closed here: a second answer in the interval of a sample refused as continuing
the reading (answers bunched), and one SYNC sent long after the last (the cycle held up
95 ms), whose motion covers how far the reading was refused beyond its reach.

In review (a single remembered reading, with the largest excess of any): a stuck reading
interleaved with another refused one (a garbage value now and then, or two false values)
was taken all the same; an offset reading that the turning drum carried past the reference
was taken there; and a true drum was held for good after a far glitch followed by a near
miss, or after a glitch a few steps ahead followed by a SYNC sent late.
"""
from __future__ import annotations

import pytest

from test_canopen_policy import FEEDBACK_TIMEOUT, MAX_SPEED, PERIOD, SCALE
from test_canopen_policy_stamps import SIGNALS, make_rig

MOST = round(FEEDBACK_TIMEOUT / PERIOD)   # SYNC periods of motion credit at most
CAP = MAX_SPEED * FEEDBACK_TIMEOUT        # rad, the most a reference may move between samples
#: SYNC timing: periods from one SYNC's send time to the next one's
TIMINGS = {"on time": 1.0, "sent late": 3.0}


def reference_of(drive, signal: str):
    return getattr(drive, SIGNALS[signal][0])


def sample(drive, signal: str, rad: float) -> dict:
    """A sample ``rad`` from the drive's bring-up reading (shaft or drum)."""
    if signal == "shaft angle":
        return {"shaft_counts": drive.start_shaft + round(rad / SCALE)}
    return {"drum_angle": drive.start_drum + rad}


def targets(rig) -> None:
    """This SYNC's decision and targets, as the cycle computes them before sending it."""
    rig.policy.update_targets(rig.policy.update(True))


def settle(rig, drive, signal: str, syncs: int = 300) -> None:
    """Safe pretension reached at the bring-up readings, a true sample every SYNC."""
    for _ in range(syncs):
        number = rig.send_sync()
        targets(rig)
        assert rig.process(drive, stamp=rig.answer_stamp(number), **sample(drive, signal, 0.0))


@pytest.mark.parametrize("timing", TIMINGS)
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
@pytest.mark.parametrize("offset", [0.5 * CAP, 0.9 * CAP, -0.5 * CAP])
def test_a_reading_that_jumps_and_stays_off_is_never_taken(signal, timing, offset):
    """The reading jumps by half (or 0.9) the feedback timeout's motion and stays, one sample
    a SYNC, for four times the most credit: every sample is refused, the reference, the mark
    that keeps recover() refused, the window's drum angle and the target stay where they
    were. Before the fix the reading was taken once the credit covered it (at half the cap:
    after 10 SYNCs on time, after 4 of them sent 3 periods late, the cycle held up)."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    reference, target = reference_of(drive, signal), drive.target_counts
    window = drive.window_drum_angle
    results = []
    for _ in range(4 * MOST):
        number = rig.send_sync(periods=TIMINGS[timing])
        targets(rig)
        results.append(rig.process(drive, stamp=rig.answer_stamp(number), source="node 1",
                                   **sample(drive, signal, offset)))
        assert reference_of(drive, signal) == reference
        assert signal in drive.implausible
        assert drive.target_counts == target and drive.window_drum_angle == window
    assert not any(results)
    assert rig.policy.implausible_samples == 4 * MOST
    assert rig.faults and rig.faults[0][:2] == ("winch_1", f"implausible {signal}")
    assert any("continuing the reading" in message for *_, message in rig.faults)


@pytest.mark.parametrize("timing", TIMINGS)
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
@pytest.mark.parametrize("again", ["same stamp", "previous interval"])
def test_a_reading_that_stays_off_answered_twice_an_interval_is_never_taken(signal, timing,
                                                                            again):
    """As above, each answer processed twice (answers bunched while the bridge is held up):
    the second in the same SYNC interval as the first, or stamped into the one before. Once
    the reference's credit covered the offset, the second sample in the interval of a sample
    refused as continuing the reading was judged by the credit alone and taken (seen on a
    loaded machine): no credit grew only up to the interval of the first refused sample."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    reference = reference_of(drive, signal)
    numbers = [rig.sync]                     # the last SYNC settled (the reference's)
    for _ in range(4 * MOST):
        numbers.append(rig.send_sync(periods=TIMINGS[timing]))
        targets(rig)
        first, second = numbers[-1], numbers[-1 if again == "same stamp" else -2]
        for number in (first, second):
            assert not rig.process(drive, stamp=rig.answer_stamp(number),
                                   **sample(drive, signal, 0.5 * CAP))
        assert reference_of(drive, signal) == reference and signal in drive.implausible


@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
@pytest.mark.parametrize("held_up", [10, 15, 19])
def test_a_reading_that_stays_off_through_a_hold_up_is_never_taken(signal, held_up):
    """Off by 0.9 of the feedback timeout's motion (18 periods' motion), refused on time until
    the credit all but covers it, then one SYNC sent ``held_up`` periods after the last (the
    cycle thread held up: 95 ms, 19 periods, was seen on a loaded 2-core machine): the
    credit covers the reading, and twice the motion of the hold-up covers how far it was
    refused beyond its reach, so no true reading could be told from it by that motion
    alone; it has not moved, though: refused, and on after it. Without that rule the
    reading was taken after the hold-up (the shaft dragged 1.9 rad in the loaded test)."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    reference = reference_of(drive, signal)
    offset = 0.9 * CAP
    for periods in [1.0] * (20 - held_up) + [float(held_up)] + [1.0] * (2 * MOST):
        number = rig.send_sync(periods=periods)
        targets(rig)
        assert not rig.process(drive, stamp=rig.answer_stamp(number),
                               **sample(drive, signal, offset)), periods
        assert reference_of(drive, signal) == reference and signal in drive.implausible


@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_an_offset_reading_seen_once_before_a_hold_up_that_covers_it_is_taken(signal):
    """The accepted cost (check_feedback): an encoder 0.9 of the feedback timeout's motion
    off on a drum turning at half max_speed towards the reference's side, refused once, then
    a SYNC 19 periods late: the reading moved on with the drum, as the drum could have got
    there from the reference, and one sample does not tell a glitch from a fault that stays.
    Taken once the credit covers it, as a jump during the hold-up is (no sample before it)."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    results = []
    true = 0.0
    for periods in (1.0, 19.0):
        number = rig.send_sync(periods=periods)
        true -= 0.5 * MAX_SPEED * PERIOD * periods
        results.append(rig.process(drive, stamp=rig.answer_stamp(number),
                                   **sample(drive, signal, true + 0.9 * CAP)))
    assert results == [False, True]
    assert not drive.implausible


@pytest.mark.parametrize("timing", TIMINGS)
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
@pytest.mark.parametrize("others", ["garbage now and then", "another one alternating",
                                    "another one each interval"])
def test_a_reading_that_stays_off_among_other_refused_ones_is_never_taken(signal, timing,
                                                                          others):
    """Off by half the feedback timeout's motion, with other refused readings in between: a
    garbage value every tenth sample, a second false reading (the other way off) every other
    sample, or one after each of its answers. Each is remembered on its own, so the stuck
    one is never taken (with one reading remembered, the latest, it was after each other
    one: the reference became the stuck reading)."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    reference = reference_of(drive, signal)
    for k in range(4 * MOST):
        number = rig.send_sync(periods=TIMINGS[timing])
        targets(rig)
        if others == "garbage now and then":
            readings = [1e4 if k % 10 == 9 else 0.5 * CAP]
        elif others == "another one alternating":
            readings = [0.5 * CAP if k % 2 else -0.5 * CAP]
        else:
            readings = [0.5 * CAP, -0.5 * CAP]
        for reading in readings:
            assert not rig.process(drive, stamp=rig.answer_stamp(number),
                                   **sample(drive, signal, reading)), (k, reading)
        assert reference_of(drive, signal) == reference and signal in drive.implausible


@pytest.mark.parametrize("timing, offset", [("on time", 0.5 * CAP), ("sent late", 0.9 * CAP)])
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_an_offset_reading_the_drum_turns_past_the_reference_is_never_taken(signal, timing,
                                                                            offset):
    """An encoder off by a constant (a multi-turn count lost) on a drum turning at 0.9
    max_speed towards the reference's side: the reading walks to the reference, past it and
    on, continuing the one refused first (off by more than twice the motion between two
    samples: with SYNCs 3 periods late, 0.9 of the cap). Never taken: a rule that took a
    reading back within a period's motion of the reference took it there, and the
    reference then followed the offset encoder (off by the offset for good, no mark)."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    reference = reference_of(drive, signal)
    true = 0.0
    for _ in range(4 * MOST):
        number = rig.send_sync(periods=TIMINGS[timing])
        true -= 0.9 * MAX_SPEED * PERIOD * TIMINGS[timing]
        targets(rig)
        assert not rig.process(drive, stamp=rig.answer_stamp(number),
                               **sample(drive, signal, true + offset))
        assert reference_of(drive, signal) == reference and signal in drive.implausible
    assert true + offset < -0.5 * CAP                       # it did pass the reference


@pytest.mark.parametrize("timing", TIMINGS)
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_a_reading_that_stays_off_and_walks_on_is_never_taken(signal, timing):
    """Off by half the feedback timeout's motion, then walking further at half max_speed (an
    encoder off by a count of turns while the drum turns): refused, first as a continuation,
    then as beyond any credit; the reference stays."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    reference = reference_of(drive, signal)
    walked = 0.5 * CAP
    for _ in range(4 * MOST):
        number = rig.send_sync(periods=TIMINGS[timing])
        walked += 0.5 * MAX_SPEED * PERIOD * TIMINGS[timing]
        targets(rig)
        assert not rig.process(drive, stamp=rig.answer_stamp(number),
                               **sample(drive, signal, walked))
        assert reference_of(drive, signal) == reference


@pytest.mark.parametrize("timing, taken", [("on time", [False, False, True, True]),
                                           ("sent late", [False, True, True, True])])
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_a_jump_of_no_more_than_two_periods_motion_beyond_its_reach_is_taken_in_time(
        signal, timing, taken):
    """The accepted cost (check_feedback): a reading refused by no more than two periods'
    motion beyond its reach could be the true drum after a glitch a step or two ahead on its
    path, so it is judged by the credit as before: 1.8 periods' motion beyond its first reach
    and staying, it is taken once the credit covers it (with a sample every SYNC, three
    SYNCs; with each SYNC 3 periods late, the next one)."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    between = MAX_SPEED * PERIOD * TIMINGS[timing]   # rad the drum may turn between SYNCs
    offset = between + 1.8 * MAX_SPEED * PERIOD      # the first reach, then 1.8 periods'
    results = []
    for _ in range(4):
        number = rig.send_sync(periods=TIMINGS[timing])
        results.append(rig.process(drive, stamp=rig.answer_stamp(number),
                                   **sample(drive, signal, offset)))
    assert results == taken
    assert not drive.implausible


@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_a_reading_back_at_the_reference_is_taken_again(signal):
    """The reading off, then back where it was (the encoder recovered): taken, the mark cleared,
    so recover() is allowed; the next steps are judged as usual."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    for _ in range(3 * MOST):
        number = rig.send_sync()
        assert not rig.process(drive, stamp=rig.answer_stamp(number),
                               **sample(drive, signal, 0.5 * CAP))
    number = rig.send_sync()
    assert rig.process(drive, stamp=rig.answer_stamp(number),
                       **sample(drive, signal, 0.9 * MAX_SPEED * PERIOD))
    assert not drive.implausible
    number = rig.send_sync()
    assert rig.process(drive, stamp=rig.answer_stamp(number),
                       **sample(drive, signal, 1.8 * MAX_SPEED * PERIOD))


@pytest.mark.parametrize("timing", TIMINGS)
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
@pytest.mark.parametrize("glitch", [("at", 100.0), ("at", 0.5 * CAP), ("at", -0.5 * CAP),
                                    ("steps ahead", 1.5), ("steps ahead", 2.5),
                                    ("steps ahead", 4.0)])
def test_after_a_glitch_the_turning_drum_is_followed(signal, timing, glitch):
    """The drum turning at 0.9 max_speed, every sample taken; one sample a glitch: at 100 rad
    or half the cap either way from the bring-up reading (far off), or 1.5 to 4 periods'
    motion ahead of the true reading (a near miss on the drum's path). Refused and latched;
    the true samples after it are taken on every SYNC, so the window follows the drum (a
    held window lets the true force run away)."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    step = MAX_SPEED * PERIOD * TIMINGS[timing]      # rad the drum may turn between SYNCs
    kind, amount = glitch
    true = 0.0
    for k in range(60):
        number = rig.send_sync(periods=TIMINGS[timing])
        true += 0.9 * step
        targets(rig)
        reading = true if k != 30 else (amount if kind == "at" else true + amount * step)
        taken = rig.process(drive, stamp=rig.answer_stamp(number),
                            **sample(drive, signal, reading))
        assert taken == (k != 30), k
        assert (signal in drive.implausible) == (k == 30), k
    # The glitch is the one sample refused. (With every SYNC 3 periods late the drum turns
    # 2.7 steps a cycle, more than the window follows: the lag fault, as without a glitch.)
    refusals = [message for _, kind, message in rig.faults
                if message.startswith(f"feedback fault: implausible {signal}")]
    assert len(refusals) == 1 and rig.policy.implausible_samples == 1
    if timing == "on time":
        assert len(rig.faults) == 1


@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_a_second_sample_in_the_refused_ones_interval_is_judged_by_the_reference(signal):
    """A sample refused far off, then, in the same SYNC interval, one within the credit of the
    reference (a late true answer): taken, as before (no credit grew meanwhile)."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    number = rig.send_sync()
    assert not rig.process(drive, stamp=rig.answer_stamp(number),
                           **sample(drive, signal, 5.0 * MAX_SPEED * PERIOD))
    assert rig.process(drive, stamp=rig.answer_stamp(number),
                       **sample(drive, signal, 0.9 * MAX_SPEED * PERIOD))
    assert not drive.implausible


@pytest.mark.parametrize("timing", TIMINGS)
@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
@pytest.mark.parametrize("near_miss", [0.5, 1.5])
def test_a_far_glitch_then_a_near_miss_holds_no_true_sample(signal, timing, near_miss):
    """The drum turning at 0.9 max_speed; one sample 100 rad off, the next ``near_miss``
    periods' motion beyond the credit (a near miss: less than two periods'): both refused,
    every true sample after them taken. Remembered with the far glitch's excess, the near
    miss held every true sample after it for good (each continued the one before), the
    window held while the drum turned."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    between = MAX_SPEED * PERIOD * TIMINGS[timing]   # rad the drum may turn between SYNCs
    true = 0.0
    for k in range(60):
        number = rig.send_sync(periods=TIMINGS[timing])
        true += 0.9 * between
        # the near miss: ``near_miss`` periods' motion beyond the credit of two SYNCs
        miss = true + 0.2 * between + near_miss * MAX_SPEED * PERIOD
        reading = {30: 100.0, 31: miss}.get(k, true)
        taken = rig.process(drive, stamp=rig.answer_stamp(number),
                            **sample(drive, signal, reading))
        assert taken == (k not in (30, 31)), k
    assert not drive.implausible and rig.policy.implausible_samples == 2


@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
@pytest.mark.parametrize("late, ahead", [(2.0, 2.5), (3.0, 3.0)])
def test_a_glitch_ahead_then_a_sync_sent_late_holds_no_true_sample(signal, late, ahead):
    """The drum turning at 0.9 max_speed, a sample every SYNC; one sample ``ahead`` periods'
    motion ahead of the true reading (refused, and remembered: beyond the credit by more
    than two periods' motion), then one SYNC ``late`` periods after the last: the true
    sample lands within a period's motion of the glitch. A glitch seen once holds no true
    sample: taken, and every one after it (held for good when a reading seen once counted as
    stuck there)."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    true = 0.0
    for k in range(60):
        periods = late if k == 31 else 1.0
        number = rig.send_sync(periods=periods)
        true += 0.9 * MAX_SPEED * PERIOD * periods
        targets(rig)
        reading = true + ahead * MAX_SPEED * PERIOD if k == 30 else true
        taken = rig.process(drive, stamp=rig.answer_stamp(number),
                            **sample(drive, signal, reading))
        assert taken == (k != 30), k
    assert not drive.implausible and rig.policy.implausible_samples == 1


@pytest.mark.parametrize("signal", ["shaft angle", "drum angle"])
def test_a_reference_left_behind_by_a_stale_encoder_holds_the_signal_until_restart(signal):
    """The accepted cost (check_feedback) the other way round: the encoder repeats its last
    value for three samples while the drum turns at 0.9 max_speed, so the reference (taken
    again each time) falls 2.7 periods' motion behind; the true samples after it are each
    refused, the first beyond its credit, the later ones continuing it (no different from an
    offset encoder on a turning drum), the mark kept: recover() stays refused, and the
    signal is taken again only from the readings that start_from (stop() and start()) reads
    by SDO."""
    rig, drive = make_rig()
    settle(rig, drive, signal)
    true = stale = 0.0
    for k in range(40):
        number = rig.send_sync()
        true += 0.9 * MAX_SPEED * PERIOD
        if k < 5:
            stale = true
        taken = rig.process(drive, stamp=rig.answer_stamp(number),
                            **sample(drive, signal, stale if k < 8 else true))
        assert taken == (k < 8), k
    assert signal in drive.implausible and rig.faults
    # stop() and start(): a new session reads the signal by SDO (the other one as it was)
    read = sample(drive, signal, true)
    rig.policy.start_from(drive, read.get("shaft_counts", drive.shaft_reference),
                          read.get("drum_angle", drive.drum_reference), rig.sync)
    drive.implausible.clear()                  # the drive's runtime reset, as the bridge's
    number = rig.send_sync()
    assert rig.process(drive, stamp=rig.answer_stamp(number),
                       **sample(drive, signal, true + 0.9 * MAX_SPEED * PERIOD))
    assert not drive.implausible
