"""The CANopen edge of the winches of one bus, ROS-free.

``CanopenBridge(bus, params)``: start(), command({winch: shaft_angle}), states(), stop(), and
the services init(), halt(), recover(). See :mod:`.bridge` for the protocol and the safe
pretension policy, :mod:`.config` for the parameter keys.
"""
from .bridge import BridgePhase, BridgeStatus, CanopenBridge, open_bus
from .cia402 import Cia402State
from .config import BridgeConfig, ObjectSource, WinchConfig, bridge_config_from_params
from .diagnostics import DiagnosticEvent, DiagnosticLevel
from .drive import WinchDriveState
from .errors import BridgeError, BridgeStateError, BringUpCancelled, BringUpError, CommandError

__all__ = [
    "CanopenBridge",
    "BridgePhase",
    "BridgeStatus",
    "open_bus",
    "Cia402State",
    "BridgeConfig",
    "WinchConfig",
    "ObjectSource",
    "bridge_config_from_params",
    "DiagnosticEvent",
    "DiagnosticLevel",
    "WinchDriveState",
    "BridgeError",
    "BridgeStateError",
    "BringUpError",
    "BringUpCancelled",
    "CommandError",
]
