"""reathm_sim.sample_grid: each sample instant handed over at the instant itself, a late
tick's missed instants at once and in order, nothing before its lead (a fake clock that
sleeps move)."""
from __future__ import annotations

import math

import pytest

from reathm_sim.sample_grid import SampleGrid


class FakeClock:
    def __init__(self, now: float = 0.0):
        self.now = now
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0.0
        self.sleeps.append(seconds)
        self.now += seconds


def grid(now: float, samples: int = 0, lead: float = 0.5e-3):
    clock = FakeClock(now)
    sample_grid = SampleGrid(5e-3, lead, clock, clock.sleep)
    sample_grid.samples = samples          # the instants the ticks before have sent
    return clock, sample_grid


def hand_overs(clock, sample_grid, work: float = 0.0):
    """(instant, clock) at each hand-over; ``work``: what the caller's sending of the first
    takes (the others take no time)."""
    seen = []
    for instant in sample_grid.due_instants():
        seen.append((instant, clock.now))
        clock.now += work if len(seen) == 1 else 0.0
    return seen


def test_a_tick_in_the_lead_hands_the_instant_over_at_the_instant_itself():
    clock, sample_grid = grid(now=4.7e-3, samples=1)
    (instant, at), = hand_overs(clock, sample_grid, work=0.8e-3)
    assert instant == pytest.approx(5e-3)
    assert at == pytest.approx(5e-3)                 # not before its instant, nor after
    assert clock.sleeps == [pytest.approx(0.3e-3)]
    assert sample_grid.next_instant == pytest.approx(10e-3)


def test_a_late_tick_hands_over_every_missed_instant_at_once_in_order():
    clock, sample_grid = grid(now=12e-3)
    seen = hand_overs(clock, sample_grid)
    assert [instant for instant, _ in seen] == pytest.approx([0.0, 5e-3, 10e-3])
    assert clock.sleeps == []
    assert sample_grid.samples == 3
    assert sample_grid.next_instant == pytest.approx(15e-3)


def test_sending_that_runs_into_the_next_lead_sends_the_next_instant_too():
    clock, sample_grid = grid(now=4.9e-3, samples=1)
    seen = hand_overs(clock, sample_grid, work=4.7e-3)   # done at 9.7 ms: 10 ms within lead
    assert [instant for instant, _ in seen] == pytest.approx([5e-3, 10e-3])
    assert seen[1][1] == pytest.approx(10e-3)


def test_an_instant_beyond_the_lead_waits_for_the_next_tick():
    clock, sample_grid = grid(now=4.0e-3, samples=1)   # 1 ms before 5 ms, lead 0.5 ms
    assert hand_overs(clock, sample_grid) == []
    assert clock.sleeps == [] and sample_grid.samples == 1


@pytest.mark.parametrize("period, lead", [(0.0, 0.0), (-5e-3, 0.0), (math.nan, 0.0),
                                          (5e-3, -1e-3), (5e-3, 5e-3), (5e-3, math.inf)])
def test_a_period_or_lead_out_of_range_is_refused_with_its_value(period, lead):
    clock = FakeClock()
    with pytest.raises(ValueError, match="period|lead"):
        SampleGrid(period, lead, clock, clock.sleep)
