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
:class:`WatchedTime` keeps those hold-ups and :meth:`~WatchedTime.silence` subtracts them from
the time since the last reception, up to a cap. What it may leave out is bounded twice:

* only a hold-up longer than ``threshold`` counts (scheduling jitter, a GIL hand-over, never
  do), and its owner reports each one it counts;
* a silence is shortened by at most ``cap`` (the check's timeout), so that a dead end is
  found at most ``cap`` later than on the wall clock, however often the supervisor stalls.

A silence during which the supervisor ran on time is judged in full. How finely a supervisor
can tell is set by how often it is due: a supervisor asleep until a deadline cannot tell a
stall that began while it slept, so one that judges a silence wakes a few times per timeout.
"""
from __future__ import annotations

import math
from collections import deque

__all__ = ["WatchedTime"]


class WatchedTime:
    """The hold-ups of one supervisor, on the monotonic clock of its ``ran`` calls.

    ``threshold``: s, the shortest lateness counted as a hold-up (below it: jitter).
    ``horizon``: s, how long a hold-up is remembered (at least the longest silence asked
    about; older ones are forgotten, which can only lengthen a silence).
    """

    def __init__(self, threshold: float, horizon: float):
        if not (math.isfinite(threshold) and threshold >= 0.0):
            raise ValueError(f"threshold must be finite and >= 0 s, got {threshold!r}")
        if not (math.isfinite(horizon) and horizon > 0.0):
            raise ValueError(f"horizon must be finite and > 0 s, got {horizon!r}")
        self.threshold = threshold
        self.horizon = horizon
        self._held_up: deque[tuple[float, float]] = deque()   # (start, end), oldest first

    def ran(self, now: float, due: float) -> float:
        """The supervisor runs at ``now``, due at ``due``: returns the hold-up (s) this
        counts, ``now - due`` when that exceeds the threshold, else 0."""
        while self._held_up and self._held_up[0][1] < now - self.horizon:
            self._held_up.popleft()
        if not now - due > self.threshold:
            return 0.0
        start = due
        if self._held_up and start < self._held_up[-1][1]:   # overlaps the last: merge
            start = min(start, self._held_up.pop()[0])
        self._held_up.append((start, now))
        return now - due

    def unwatched(self, since: float, now: float) -> float:
        """s of ``[since, now]`` in which the supervisor was held up."""
        total = 0.0
        for start, end in reversed(self._held_up):
            if end <= since:
                break
            total += max(min(end, now) - max(start, since), 0.0)
        return total

    def silence(self, since: float | None, now: float, cap: float) -> float:
        """s of ``[since, now]`` the supervisor watched: the time since ``since`` (the last
        reception) less its own hold-ups in between, less ``cap`` s at most; inf for
        ``since`` None (nothing received yet)."""
        if since is None:
            return math.inf
        elapsed = now - since
        return max(elapsed - min(self.unwatched(since, now), cap), 0.0)
