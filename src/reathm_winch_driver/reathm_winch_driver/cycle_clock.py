"""When a winch controller runs its control cycle.

The cycle runs on each f_c, for the lowest latency from pose to theta_c. While no f_c arrives
(start-up, a stale pipeline) it runs on the drive's clock: on each winch state that comes more
than :data:`STATE_FALLBACK_PERIODS` control periods after the last cycle, so the supervisor
keeps commanding (safe pretension on stale f_c). Should the states stop too, a watchdog runs it
:data:`WATCHDOG_PERIODS` control periods after the last cycle. The winch_controller node and
the in-process loop (reathm_sim.hybrid_loop) both ask this object, so they cycle alike.
"""
from __future__ import annotations

import math

__all__ = ["STATE_FALLBACK_PERIODS", "WATCHDOG_PERIODS", "ControlCycleClock"]

#: A winch state this many control periods after the last cycle starts one.
STATE_FALLBACK_PERIODS = 1.5
#: With no f_c and no winch state, the watchdog starts a cycle this many periods after the last.
WATCHDOG_PERIODS = 3.0


class ControlCycleClock:
    """The cycle policy of one winch controller, on the clock of its ``command`` calls."""

    def __init__(self, control_period: float):
        """``control_period``: s, > 0 (``winch_controller.control_period``)."""
        if not (math.isfinite(control_period) and control_period > 0.0):
            raise ValueError(f"control_period must be finite and > 0, got {control_period!r}")
        self.control_period = control_period
        self.last_cycle = -math.inf

    def started(self, now: float) -> None:
        """A cycle runs at ``now`` (on an f_c, or because one of the checks below said so)."""
        self.last_cycle = now

    def due_on_state(self, now: float) -> bool:
        """A winch state arrived at ``now``: does it start a cycle (no f_c drives them)?"""
        return now - self.last_cycle > STATE_FALLBACK_PERIODS * self.control_period

    def due_on_watchdog(self, now: float) -> bool:
        """The watchdog fires at ``now``: have both f_c and the winch states stopped?"""
        return now - self.last_cycle > WATCHDOG_PERIODS * self.control_period
