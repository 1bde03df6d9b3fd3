"""The bridge's diagnostics: events reported once, repeats counted, latched faults kept apart.

:class:`DiagnosticsLog` keeps the last events and the ones not yet drained. An event identical
to one reported within the last second (level, winch, message, code) is not reported again;
its repeats are reported once with their number (``DiagnosticEvent.count``) when that second
is over. The first report of every latched fault is kept apart (:meth:`keep_latched`) and
comes first out of :meth:`drain`, so that no flood of other events pushes it out. It shares
the bridge's lock (every method takes it) and wakes the bridge's waiters on every event.
"""
from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable

from .diagnostics import DiagnosticEvent, DiagnosticLevel

__all__ = ["DiagnosticsLog"]

logger = logging.getLogger("reathm_winch_driver.canopen_bridge.bridge")

REPEAT_WINDOW = 1.0          # s, an identical event within this time is counted, not reported
MAX_REPEAT_KEYS = 2000       # distinct events tracked for repeats (older ones are summarised)
MAX_LATCHED_REPORTS = 64     # first reports of latched faults kept apart from the buffers
EVENT_BUFFER = 1000


class DiagnosticsLog:
    """Events of one bridge (module docstring). ``changed``: the bridge's condition, notified
    on every event; its lock guards everything here."""

    def __init__(self, changed: threading.Condition,
                 clock: Callable[[], float] = time.monotonic,
                 wall_clock: Callable[[], float] = time.time):
        self._changed = changed
        self._lock = changed
        self._clock = clock
        self._wall_clock = wall_clock
        self._events: deque[DiagnosticEvent] = deque(maxlen=EVENT_BUFFER)
        self._undrained: deque[DiagnosticEvent] = deque(maxlen=EVENT_BUFFER)
        self._latched: list[DiagnosticEvent] = []
        self._undrained_latched: list[DiagnosticEvent] = []
        self._repeats: dict[tuple, list] = {}   # key -> [reported at, repeats, event]
        self._next_repeat_flush = -math.inf
        self._callbacks: list[Callable[[DiagnosticEvent], None]] = []

    def add_callback(self, callback: Callable[[DiagnosticEvent], None]) -> None:
        self._callbacks.append(callback)

    def report(self, level: DiagnosticLevel, winch: str | None, message: str,
               code: int | None = None, *, repeatable: bool = True,
               count: int = 1) -> DiagnosticEvent:
        """Report one event; an identical one reported within REPEAT_WINDOW is only counted
        (reported later by :meth:`flush_repeats`). The event (or the one it repeats) is
        returned."""
        now = self._clock()
        with self._lock:
            key = (level, winch, message, code)
            if repeatable:
                seen = self._repeats.get(key)
                if seen is not None and now - seen[0] < REPEAT_WINDOW:
                    seen[1] += 1
                    return seen[2]
            event = DiagnosticEvent(level=level, winch=winch, message=message,
                                    stamp=self._wall_clock(), code=code, count=count)
            if repeatable:
                if len(self._repeats) >= MAX_REPEAT_KEYS:
                    self.flush_repeats(now, everything=True)
                self._repeats[key] = [now, 0, event]
            self._publish(event)
            return event

    def flush_repeats(self, now: float | None = None, everything: bool = False) -> None:
        """Report the repeats of every event whose window is over, once, with their number
        (looked at every tenth of the window)."""
        now = self._clock() if now is None else now
        with self._lock:
            if not everything and now < self._next_repeat_flush:
                return
            self._next_repeat_flush = now + 0.1 * REPEAT_WINDOW
            for key, (since, repeats, event) in list(self._repeats.items()):
                if not everything and now - since < REPEAT_WINDOW:
                    continue
                del self._repeats[key]
                if repeats:
                    summary = DiagnosticEvent(
                        level=event.level, winch=event.winch,
                        message=f"{key[2]} (repeated {repeats} times in {now - since:.1f} s)",
                        stamp=self._wall_clock(), code=event.code, count=repeats)
                    if not everything:   # its next repeats are counted from the summary on
                        self._repeats[key] = [now, 0, summary]
                    self._publish(summary)

    def keep_latched(self, event: DiagnosticEvent) -> None:
        """Keep the first report of a latched fault apart (at most MAX_LATCHED_REPORTS)."""
        with self._lock:
            if len(self._latched) < MAX_LATCHED_REPORTS:
                self._latched.append(event)
                self._undrained_latched.append(event)

    def clear_latched(self) -> None:
        with self._lock:
            self._latched.clear()

    def drain(self) -> list[DiagnosticEvent]:
        """The events since the previous drain (at most the last EVENT_BUFFER), the first
        report of every latched fault since then first."""
        with self._lock:
            latched = list(self._undrained_latched)
            kept = {id(event) for event in latched}
            events = latched + [event for event in self._undrained if id(event) not in kept]
            self._undrained.clear()
            self._undrained_latched.clear()
            return events

    @property
    def events(self) -> tuple[DiagnosticEvent, ...]:
        """The last EVENT_BUFFER events, after the first report of every latched fault that
        has already left them."""
        with self._lock:
            recent = {id(event) for event in self._events}
            return tuple([event for event in self._latched if id(event) not in recent]
                         + list(self._events))

    @property
    def latched(self) -> tuple[DiagnosticEvent, ...]:
        with self._lock:
            return tuple(self._latched)

    def _publish(self, event: DiagnosticEvent) -> None:
        level, winch, message = event.level, event.winch, event.message
        with self._lock:
            self._events.append(event)
            self._undrained.append(event)
            logger.log({DiagnosticLevel.OK: logging.INFO, DiagnosticLevel.WARN: logging.WARNING}
                       .get(level, logging.ERROR), "%s%s", f"[{winch}] " if winch else "", message)
            for callback in list(self._callbacks):
                try:
                    callback(event)
                except Exception:   # a broken callback must not break the bridge
                    logger.exception("diagnostics callback failed")
            self._changed.notify_all()
