"""The sample instants of a real-time simulator: each handed over at the instant itself.

The simulator's timer ticks ``lead`` before each instant k period of its grid (sim time); a
tick waits for the instant and hands it to the caller, who sends the instant's samples: the
motion capture's pose first (acquired a delay before, it is at hand), then the physics up to
the instant and the winch states of it. So the timer's latency, as long as it is below the
lead, does not hold the pose back (an rclpy timer's tick comes about 0.3 ms late on the test
VM: ticking 0.2 ms after the instant, the simulator's pose reached the numerical node 0.65 ms
after it, and 0.25 ms after it this way, bench/loop.py). A tick that comes
late hands over every instant it missed at once, in order (a buffered DAQ's burst, each
sample with its own stamp), so the grid stays uniform.

The lead is short: the simulator runs one thread, and a command that arrives while its tick
waits is taken after it (a tick that integrated the physics first, 1.5 ms before the instant,
held the late commands of the tail up by as much: in three runs alternating with the tree
before it on the test VM the loop's p99 was 5.7-6.1 ms against 3.8-4.5 ms).
"""
from __future__ import annotations

import math
from typing import Callable, Iterator

__all__ = ["SampleGrid"]


class SampleGrid:
    """The instants k ``period`` (k = 0, 1, ...) of a simulator, on ``clock``.

    Args:
        period: the sample period, s.
        lead: how long before an instant the caller's timer ticks, s, in [0, period).
        clock: the sim time now, s (the clock the instants are on).
        sleep: waits the given seconds (time.sleep; a test's fake clock).
    """

    def __init__(self, period: float, lead: float, clock: Callable[[], float],
                 sleep: Callable[[float], None]):
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be > 0 s, got {period}")
        if not (math.isfinite(lead) and 0.0 <= lead < period):
            raise ValueError(f"lead must be in [0, period = {period}) s, got {lead}")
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
        at once, if past)."""
        while self.next_instant <= self._clock() + self.lead:
            instant = self.next_instant
            remaining = instant - self._clock()
            if remaining > 0.0:
                self._sleep(remaining)
            yield instant
            self.samples += 1
