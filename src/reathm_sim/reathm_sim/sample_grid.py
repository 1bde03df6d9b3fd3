"""The sample instants of a real-time simulator: when each is due, and the physics before it.

The simulator's timer ticks ``lead`` before each instant k period of its grid (sim time). A
tick integrates the physics towards the instant, a step at a time, then waits for the
instant and hands it to the caller, who sends the instant's samples. The physics does not
hold a sample back: an instant that comes while the physics still runs is handed over between
two steps (the motion capture's pose of that instant was acquired a delay before, so it is at
hand), and the rest of the physics follows it. Nor does the timer's latency, as long as it
is below the lead. A tick that comes late hands over every instant it missed at once, in
order (a buffered DAQ's burst, each sample with its own stamp), so the grid stays uniform.

Between its ticks the simulator is idle, and a command that arrives is stamped and applied
when it arrives. One that arrives in the lead waits for the tick to end.
"""
from __future__ import annotations

import math
from typing import Callable, Iterator, Protocol

__all__ = ["SampleGrid", "SteppedSimulation"]

#: Rounding allowance of the step grid (s)
_TIME_TOLERANCE = 1e-9


class SteppedSimulation(Protocol):
    """What the grid drives: fixed steps of ``step`` s up to a time (BasinSimulation)."""

    @property
    def time(self) -> float: ...

    @property
    def step(self) -> float: ...

    def advance_to(self, time: float) -> float: ...


class SampleGrid:
    """The instants k ``period`` (k = 0, 1, ...) of a simulation run against ``clock``.

    Args:
        simulation: integrated in its own steps (a multiple of which is ``period``).
        period: the sample period, s.
        lead: how long before an instant the caller's timer ticks, s, in [0, period).
        clock: the sim time now, s (the clock the instants are on).
        sleep: waits the given seconds (time.sleep; a test's fake clock).
    """

    def __init__(self, simulation: SteppedSimulation, period: float, lead: float,
                 clock: Callable[[], float], sleep: Callable[[float], None]):
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be > 0 s, got {period}")
        if not (math.isfinite(lead) and 0.0 <= lead < period):
            raise ValueError(f"lead must be in [0, period = {period}) s, got {lead}")
        self._simulation = simulation
        self.period = period
        self.lead = lead
        self._clock = clock
        self._sleep = sleep
        self.samples = 0          # instants handed over so far

    @property
    def next_instant(self) -> float:
        return self.samples * self.period

    def due_instants(self) -> Iterator[float]:
        """The instants due by now + lead, oldest first, each handed over at its instant (or
        at once, if past) with the physics at most there; the caller sends its samples and
        integrates the rest (``advance_to(instant)``) before asking for the next."""
        while self.next_instant <= self._clock() + self.lead:
            instant = self.next_instant
            self._integrate_until(instant)
            remaining = instant - self._clock()
            if remaining > 0.0:
                self._sleep(remaining)
            yield instant
            self.samples += 1

    def _integrate_until(self, instant: float) -> None:
        """The physics towards ``instant``, a step at a time, until it is there or the
        instant has come."""
        simulation = self._simulation
        step = simulation.step
        while simulation.time < instant - _TIME_TOLERANCE and self._clock() < instant:
            simulation.advance_to(simulation.time + step)
