"""CiA 402 (IEC 61800-7-201) drive profile, master side: statusword decoding and the path of
controlword commands that takes a drive from any state to OPERATION ENABLED.

The statusword patterns and the numbered transitions are those of the CiA 402 power drive
system state machine (state machine figure and statusword/controlword tables of the profile);
the drive emulator in ``reathm_sim.cia402_emulator`` implements the device side independently.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = [
    "CONTROLWORD", "STATUSWORD", "POSITION_ACTUAL", "TARGET_POSITION", "MODES_OF_OPERATION",
    "MODES_OF_OPERATION_DISPLAY", "ERROR_CODE", "INTERPOLATION_TIME_PERIOD",
    "CYCLIC_SYNCHRONOUS_POSITION", "DEVICE_PROFILE_402",
    "CW_DISABLE_VOLTAGE", "CW_SHUTDOWN", "CW_SWITCH_ON", "CW_ENABLE_OPERATION", "CW_QUICK_STOP",
    "CW_FAULT_RESET",
    "Cia402State", "Transition", "state_from_statusword", "next_transition",
]

# Object dictionary indices of the CiA 402 objects the bridge uses.
ERROR_CODE = 0x603F
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
MODES_OF_OPERATION = 0x6060
MODES_OF_OPERATION_DISPLAY = 0x6061
POSITION_ACTUAL = 0x6064
TARGET_POSITION = 0x607A
INTERPOLATION_TIME_PERIOD = 0x60C2

#: Modes of operation (0x6060) value of cyclic synchronous position mode.
CYCLIC_SYNCHRONOUS_POSITION = 8
#: Low 16 bits of the device type (0x1000) of a CiA 402 drive.
DEVICE_PROFILE_402 = 402

# Controlword commands (bits 0 switch on, 1 enable voltage, 2 quick stop (low active),
# 3 enable operation, 7 fault reset on a rising edge).
CW_DISABLE_VOLTAGE = 0x0000   # transitions 7, 9, 10, 12
CW_QUICK_STOP = 0x0002        # transition 11 (and 7, 10)
CW_SHUTDOWN = 0x0006          # transitions 2, 6, 8
CW_SWITCH_ON = 0x0007         # transitions 3, 5
CW_ENABLE_OPERATION = 0x000F  # transitions 4, 16
CW_FAULT_RESET = 0x0080       # transition 15 (rising edge of bit 7)


class Cia402State(enum.Enum):
    """The eight states of the CiA 402 state machine; the value is the profile's name."""

    NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
    SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
    READY_TO_SWITCH_ON = "READY TO SWITCH ON"
    SWITCHED_ON = "SWITCHED ON"
    OPERATION_ENABLED = "OPERATION ENABLED"
    QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
    FAULT = "FAULT"
    UNKNOWN = "UNKNOWN"

    @property
    def label(self) -> str:
        return self.value

    @property
    def is_fault(self) -> bool:
        return self in (Cia402State.FAULT, Cia402State.FAULT_REACTION_ACTIVE)


# (mask, value) of the statusword for each state (CiA 402 statusword table; bits 0-3, 5, 6).
_STATUSWORD_PATTERNS = (
    (0x004F, 0x0000, Cia402State.NOT_READY_TO_SWITCH_ON),
    (0x004F, 0x0040, Cia402State.SWITCH_ON_DISABLED),
    (0x006F, 0x0021, Cia402State.READY_TO_SWITCH_ON),
    (0x006F, 0x0023, Cia402State.SWITCHED_ON),
    (0x006F, 0x0027, Cia402State.OPERATION_ENABLED),
    (0x006F, 0x0007, Cia402State.QUICK_STOP_ACTIVE),
    (0x004F, 0x000F, Cia402State.FAULT_REACTION_ACTIVE),
    (0x004F, 0x0008, Cia402State.FAULT),
)


def state_from_statusword(statusword: int) -> Cia402State:
    """The CiA 402 state a statusword (0x6041) reports."""
    for mask, value, state in _STATUSWORD_PATTERNS:
        if statusword & mask == value:
            return state
    return Cia402State.UNKNOWN


@dataclass(frozen=True)
class Transition:
    """One step towards OPERATION ENABLED: send ``controlword``, expect ``target``."""

    step: str                 # name used in errors and diagnostics, e.g. "enable operation"
    controlword: int
    target: Cia402State
    number: int | None        # CiA 402 transition number; None for an automatic one


_PATH_TO_OPERATION_ENABLED = {
    Cia402State.NOT_READY_TO_SWITCH_ON:
        Transition("wait for self-test (automatic)", CW_DISABLE_VOLTAGE,
                   Cia402State.SWITCH_ON_DISABLED, 1),
    Cia402State.FAULT_REACTION_ACTIVE:
        Transition("wait for fault reaction (automatic)", CW_DISABLE_VOLTAGE,
                   Cia402State.FAULT, 14),
    Cia402State.FAULT:
        Transition("fault reset", CW_FAULT_RESET, Cia402State.SWITCH_ON_DISABLED, 15),
    Cia402State.SWITCH_ON_DISABLED:
        Transition("shutdown", CW_SHUTDOWN, Cia402State.READY_TO_SWITCH_ON, 2),
    Cia402State.READY_TO_SWITCH_ON:
        Transition("switch on", CW_SWITCH_ON, Cia402State.SWITCHED_ON, 3),
    Cia402State.SWITCHED_ON:
        Transition("enable operation", CW_ENABLE_OPERATION, Cia402State.OPERATION_ENABLED, 4),
    Cia402State.QUICK_STOP_ACTIVE:
        Transition("enable operation from quick stop", CW_ENABLE_OPERATION,
                   Cia402State.OPERATION_ENABLED, 16),
}


def next_transition(state: Cia402State) -> Transition:
    """The next step on the way from ``state`` to OPERATION ENABLED.

    Raises ValueError for OPERATION ENABLED itself (nothing to do) and for an undecodable
    statusword.
    """
    try:
        return _PATH_TO_OPERATION_ENABLED[state]
    except KeyError:
        raise ValueError(f"no transition towards OPERATION ENABLED from {state.label}") from None
