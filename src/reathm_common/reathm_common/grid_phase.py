"""Whether a periodic timer ticks where it should on its grid, from its first ticks.

An rclpy timer's ticks come a whole number of periods after the instant it was made, so a
timer meant to tick at epoch + margin + k period is made at that phase
(``reathm_common.ros.create_grid_timer``). A process preempted between the wait for the phase
and the timer's making (a busy start-up, before its real-time priority is set) keeps the slip
for the whole run: the simulator's ticks came 0.9 ms late at 8 winches in one of two runs, and
each pose with them. The first ticks tell: their median offset from the grid, beyond the
timer's own latency, asks for the timer to be made again. An rcl timer does not tick early, so
a median before the grid instant (beyond a clock reading's allowance) is a slip of nearly a
whole period, and asks the same.

ROS-free; the clock readings are the caller's.
"""
from __future__ import annotations

import math
import statistics

__all__ = ["GridPhaseCheck", "EARLY_ALLOWANCE"]

#: How far before its grid instant a tick on phase may read the clock, s (the timer and the
#: reading are on the same clock, a few microseconds apart).
EARLY_ALLOWANCE = 1e-4


class GridPhaseCheck:
    """Judges the ticks of one timer against the grid epoch + margin + k period.

    Args:
        period: the timer's period, s.
        epoch, margin: the grid (s, on the clock of the readings).
        tolerance: the median lateness of a timer on phase (its latency) may reach this, s;
            one earlier than ``EARLY_ALLOWANCE`` before the instant is off phase.
        samples: ticks per judgement.
        attempts: judgements that may ask for a new timer; after those (or the first on
            phase) the check is done.
    """

    def __init__(self, period: float, epoch: float, margin: float, tolerance: float,
                 samples: int = 40, attempts: int = 3):
        if not (math.isfinite(period) and period > 0.0):
            raise ValueError(f"period must be > 0 s, got {period}")
        if not (math.isfinite(tolerance) and 0.0 < tolerance < period / 2.0):
            raise ValueError(f"tolerance must be in (0, period / 2) s, got {tolerance}")
        if samples < 1 or attempts < 0:
            raise ValueError(f"samples must be >= 1 and attempts >= 0, got {samples}, "
                             f"{attempts}")
        self._period = period
        self._origin = epoch + margin
        self._tolerance = tolerance
        self._samples = samples
        self._attempts = attempts
        self._lateness: list[float] = []
        #: The median lateness of each judgement so far, s.
        self.judged: list[float] = []

    @property
    def done(self) -> bool:
        return self._attempts == 0

    def lateness(self, now: float) -> float:
        """How late a tick at ``now`` is after its grid instant, s, in [-period/2, period/2)."""
        half = self._period / 2.0
        return (now - self._origin + half) % self._period - half

    def tick(self, now: float) -> bool:
        """Count a tick at ``now``; True when the timer should be made again (its ticks' median
        lateness is beyond the tolerance); the ticks of a new timer are judged afresh."""
        if self.done:
            return False
        self._lateness.append(self.lateness(now))
        if len(self._lateness) < self._samples:
            return False
        median = statistics.median(self._lateness)
        self._lateness.clear()
        self.judged.append(median)
        if -EARLY_ALLOWANCE <= median <= self._tolerance:
            self._attempts = 0
            return False
        self._attempts -= 1
        return True
