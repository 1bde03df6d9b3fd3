"""The silence a supervisor saw: time since the other end was last heard, less the time the
supervisor was itself held up.

A heartbeat consumer or a stale-feedback check judges silence on the monotonic clock. Where the
supervisor and the end it watches share a host (the rig rehearsal: the bridge and the emulated
drives on two cores), a stall of the whole host (0.4 s was seen) stops both: the watched end
cannot send, the supervisor cannot run, and the frames that did come wait unread. On the wall
clock both ends then see more than their timeout of silence, and each blames the other: the
bridge latched "stale feedback" and "lost heartbeat" while the drives faulted on a lost master
heartbeat (EMCY 0x8130), though neither end had been silent while the other was watching.

A supervisor that runs on a schedule knows when it was held up: it ran later than it was due.
:class:`WatchedTime` keeps those hold-ups (the part of each past a tolerance) and
:meth:`~WatchedTime.silence` subtracts them from the time since the last reception. A silence
during which the supervisor ran on time is judged in full, so a dead end is still found; its
detection is delayed by the supervisor's own hold-ups only, which are reported where they
are long. How finely a supervisor can tell is set by how often it is due: a supervisor asleep
until a deadline cannot tell a stall that began while it slept, so one that judges a silence
wakes at least a few times per timeout.
"""
from __future__ import annotations

import math
from collections import deque

__all__ = ["WatchedTime"]


class WatchedTime:
    """The hold-ups of one supervisor, on the monotonic clock of its ``ran`` calls.

    ``tolerance``: s, how late past its due time the supervisor may run before the rest is its
    own hold-up (its scheduling jitter; about a period of a periodic supervisor).
    ``horizon``: s, the longest silence it is asked about (its largest timeout): hold-ups that
    ended longer ago are forgotten.
    """

    def __init__(self, tolerance: float, horizon: float):
        if not (math.isfinite(tolerance) and tolerance >= 0.0):
            raise ValueError(f"tolerance must be finite and >= 0 s, got {tolerance!r}")
        if not (math.isfinite(horizon) and horizon > 0.0):
            raise ValueError(f"horizon must be finite and > 0 s, got {horizon!r}")
        self.tolerance = tolerance
        self.horizon = horizon
        self._held_up: deque[tuple[float, float]] = deque()   # (start, end), oldest first

    def clear(self) -> None:
        """Forget every hold-up (a new session of the supervisor)."""
        self._held_up.clear()

    def ran(self, now: float, due: float) -> float:
        """The supervisor runs at ``now``, due at ``due``: returns the hold-up (s) this adds,
        the time past ``due + tolerance`` (0 for a run on time, or early)."""
        start = due + self.tolerance
        while self._held_up and self._held_up[0][1] < now - self.horizon:
            self._held_up.popleft()
        if not now > start:
            return 0.0
        if self._held_up and start < self._held_up[-1][1]:   # overlaps the last: merge
            start = self._held_up.pop()[0]
        self._held_up.append((start, now))
        return now - start

    def unwatched(self, since: float, now: float) -> float:
        """s of ``[since, now]`` in which the supervisor was held up."""
        total = 0.0
        for start, end in reversed(self._held_up):
            if end <= since:
                break
            total += max(min(end, now) - max(start, since), 0.0)
        return total

    def silence(self, since: float | None, now: float) -> float:
        """s of ``[since, now]`` the supervisor watched: the time since ``since`` (the last
        reception) less its own hold-ups in between; inf for ``since`` None (nothing
        received yet)."""
        if since is None:
            return math.inf
        return max(now - since - self.unwatched(since, now), 0.0)
