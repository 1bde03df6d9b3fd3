"""reathm_common.grid_phase: a timer whose first ticks come late on their grid by more than
its latency (its process preempted while it was made) is made again, a bounded number of
times; one on phase is left alone, whatever a single late tick says."""
from __future__ import annotations

import math

import pytest

from reathm_common.grid_phase import GridPhaseCheck

PERIOD, EPOCH, MARGIN = 5e-3, 1000.0, -0.5e-3


def check(**options):
    return GridPhaseCheck(PERIOD, EPOCH, MARGIN, tolerance=0.5e-3, samples=5, **options)


def ticks(lateness, count, first=0):
    return [EPOCH + MARGIN + (first + k) * PERIOD + lateness for k in range(count)]


def test_lateness_is_measured_from_the_grid_instant_either_way():
    phase = check()
    assert phase.lateness(EPOCH + MARGIN + 7 * PERIOD + 0.3e-3) == pytest.approx(0.3e-3)
    assert phase.lateness(EPOCH + MARGIN + 7 * PERIOD - 0.2e-3) == pytest.approx(-0.2e-3)


def test_a_timer_on_phase_is_left_alone_despite_one_late_tick():
    phase = check()
    readings = ticks(0.3e-3, 5)
    readings[2] += 2e-3                     # one tick 2 ms late: latency, not phase
    assert not any(phase.tick(now) for now in readings)
    assert phase.done and phase.judged == [pytest.approx(0.3e-3)]
    assert not phase.tick(readings[-1] + 3e-3)     # done: no more judgements


def test_a_timer_made_late_is_made_again_and_then_judged_afresh():
    phase = check()
    asks = [phase.tick(now) for now in ticks(1.4e-3, 5)]     # slipped 1.4 ms at start-up
    assert asks == [False] * 4 + [True]
    assert not phase.done
    assert not any(phase.tick(now) for now in ticks(0.25e-3, 5, first=6))   # the new one
    assert phase.done
    assert phase.judged == [pytest.approx(1.4e-3), pytest.approx(0.25e-3)]


def test_the_timer_is_made_again_at_most_attempts_times():
    phase = check(attempts=2)
    asks = [phase.tick(now) for now in ticks(1.4e-3, 20)]
    assert asks.count(True) == 2 and phase.done


@pytest.mark.parametrize("period, tolerance", [(0.0, 1e-4), (math.nan, 1e-4), (5e-3, 0.0),
                                               (5e-3, 2.5e-3), (5e-3, math.inf)])
def test_a_bad_period_or_tolerance_is_refused(period, tolerance):
    with pytest.raises(ValueError, match="period|tolerance"):
        GridPhaseCheck(period, EPOCH, MARGIN, tolerance)


def test_ticks_just_before_their_instants_are_a_slip_of_nearly_a_period():
    """An rcl timer does not tick early: a median 0.4 ms before the instant is a 4.6 ms slip,
    whose ticks would hand over nothing until the next period; a few microseconds of clock
    reading are not."""
    phase = check()
    assert [phase.tick(now) for now in ticks(-0.4e-3, 5)][-1] is True
    phase = check()
    assert not any(phase.tick(now) for now in ticks(-0.02e-3, 5)) and phase.done
