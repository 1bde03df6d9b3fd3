"""Diagnostic events of the bridge, in the shape of diagnostic_msgs/DiagnosticStatus."""
from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["DiagnosticLevel", "DiagnosticEvent"]


class DiagnosticLevel(enum.IntEnum):
    """The levels of diagnostic_msgs/DiagnosticStatus."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class DiagnosticEvent:
    """Something the bridge reports: a fault, a lost heartbeat, an EMCY, a recovery.

    ``winch`` is None for what concerns the bus or every winch; ``stamp`` is wall-clock time
    (time.time()), ``code`` the EMCY or SDO abort code when there is one. ``count`` > 1: the
    same event (level, winch, message, code) happened that many times since it was last
    reported (repeats are reported once with their count, see CanopenBridge).
    """

    level: DiagnosticLevel
    winch: str | None
    message: str
    stamp: float
    code: int | None = None
    count: int = 1
