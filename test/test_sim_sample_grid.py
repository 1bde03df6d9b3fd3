"""reathm_sim.sample_grid: each sample instant handed over at the instant itself, the physics
before it when it fits in the lead, between two steps when it does not, a late tick's missed
instants at once (a fake clock: every physics step and sleep moves it)."""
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


class FakeSimulation:
    """Steps of 1 ms, each costing ``step_cost`` s of the clock."""

    def __init__(self, clock: FakeClock, step_cost: float):
        self._clock = clock
        self._cost = step_cost
        self.steps = 0
        self.step = 1e-3

    @property
    def time(self) -> float:
        return self.steps * self.step

    def advance_to(self, time: float) -> float:
        while self.steps < math.floor(time / self.step + 1e-6):
            self.steps += 1
            self._clock.now += self._cost
        return self.time


def grid(now: float, step_cost: float, lead: float = 1.5e-3):
    clock = FakeClock(now)
    simulation = FakeSimulation(clock, step_cost)
    return clock, simulation, SampleGrid(simulation, 5e-3, lead, clock, clock.sleep)


def hand_overs(clock, simulation, sample_grid):
    """(instant, clock, sim time) at each hand-over; the caller's part: the rest of the
    physics up to the instant."""
    seen = []
    for instant in sample_grid.due_instants():
        seen.append((instant, clock.now, simulation.time))
        simulation.advance_to(instant)
    return seen


def test_a_tick_in_the_lead_does_the_physics_first_and_hands_over_at_the_instant():
    clock, simulation, sample_grid = grid(now=3.5e-3, step_cost=0.1e-3)
    sample_grid.samples = 1                # instant 0 was sent by the tick before
    simulation.steps = 3                   # the physics stopped at that tick's end
    (instant, at, sim_time), = hand_overs(clock, simulation, sample_grid)
    assert instant == pytest.approx(5e-3)
    assert at == pytest.approx(5e-3)       # not before its instant, and not after
    assert sim_time == pytest.approx(5e-3)   # the winch states of the instant are ready
    assert clock.sleeps == [pytest.approx(5e-3 - 3.5e-3 - 2 * 0.1e-3)]
    assert sample_grid.next_instant == pytest.approx(10e-3)


def test_physics_longer_than_the_lead_hands_the_instant_over_between_two_steps():
    clock, simulation, sample_grid = grid(now=3.5e-3, step_cost=0.8e-3)
    sample_grid.samples, simulation.steps = 1, 0      # five steps to go, 4 ms of work
    (instant, at, sim_time), = hand_overs(clock, simulation, sample_grid)
    assert instant == pytest.approx(5e-3)
    assert 5e-3 <= at < 5e-3 + 0.8e-3      # within one step of its instant
    assert sim_time < 5e-3                 # before the physics got there
    assert simulation.time == pytest.approx(5e-3)   # the caller integrated the rest
    assert clock.sleeps == []


def test_a_late_tick_hands_over_every_missed_instant_at_once_in_order():
    clock, simulation, sample_grid = grid(now=12e-3, step_cost=0.0)
    seen = hand_overs(clock, simulation, sample_grid)
    assert [instant for instant, _, _ in seen] == pytest.approx([0.0, 5e-3, 10e-3])
    assert clock.sleeps == []
    assert sample_grid.samples == 3
    assert sample_grid.next_instant == pytest.approx(15e-3)


def test_an_instant_beyond_the_lead_waits_for_the_next_tick():
    clock, simulation, sample_grid = grid(now=2.0e-3, step_cost=0.0)
    sample_grid.samples = 1                # next instant 5 ms: 3 ms away, lead 1.5 ms
    assert hand_overs(clock, simulation, sample_grid) == []
    assert simulation.steps == 0 and clock.sleeps == []


@pytest.mark.parametrize("period, lead", [(0.0, 0.0), (-5e-3, 0.0), (math.nan, 0.0),
                                          (5e-3, -1e-3), (5e-3, 5e-3), (5e-3, math.inf)])
def test_a_period_or_lead_out_of_range_is_refused_with_its_value(period, lead):
    clock = FakeClock()
    with pytest.raises(ValueError, match="period|lead"):
        SampleGrid(FakeSimulation(clock, 0.0), period, lead, clock, clock.sleep)
