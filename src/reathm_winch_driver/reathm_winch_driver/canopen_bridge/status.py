"""The bridge's phase and the status it reports (:meth:`.bridge.CanopenBridge.status`)."""
from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["BridgePhase", "BridgeStatus"]


class BridgePhase(enum.Enum):
    IDLE = "idle"            # constructed, never started
    STARTING = "starting"
    RUNNING = "running"
    HALTED = "halted"        # quick stop after halt()
    STOPPED = "stopped"


@dataclass(frozen=True)
class BridgeStatus:
    phase: BridgePhase
    following_commands: bool       # commands go to the drives (no safe pretension)
    accepting_commands: bool       # False while a latched fault waits for recover()
    safe_pretension_reason: str    # why safe pretension is held, "" when following
    bus_error: str                 # current bus error, "" when the bus works
    cycles: int                    # SYNC cycles sent since start()
    overruns: int                  # cycles that started late by more than one period
    rejected_frames: int = 0       # frames of the wrong length or on the bridge's own COB-IDs
    implausible_samples: int = 0   # shaft / drum samples refused as faster than max_speed
    limited_commands: int = 0      # commands clamped into the force window or rate-limited
    #: a latched fault says the shaft or drum readings are in doubt (policy.is_feedback_fault)
    feedback_fault: bool = False
    #: TPDO samples labelled by their frame's reception stamp against the SYNC send times, and
    #: by the SYNC interval they were processed in (no usable stamp: e.g. another clock)
    stamped_samples: int = 0
    unstamped_samples: int = 0
    latched_faults: tuple[str, ...] = ()   # first report of each latched fault, oldest first
