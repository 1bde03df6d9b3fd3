"""The CANopen edge of the winches of one bus, ROS-free.

``CanopenBridge(bus, params)``: start(), command({winch: shaft_angle}), states(), stop(), and
the services init(), halt(), recover(). See :mod:`.bridge` for the protocol and the safe
pretension policy, :mod:`.config` for the parameter keys.

Modules, by responsibility:

* :mod:`.bridge`: the façade :class:`CanopenBridge` (public API, shared state, faults);
* :mod:`.bringup`: bring-up, recovery and shutdown of the nodes and drives;
* :mod:`.cycle`: the cycle thread (supervision, RPDOs, SYNC, the bridge's heartbeat);
* :mod:`.callbacks`: the bus receiver and the CANopen callbacks (heartbeat, EMCY, TPDO);
* :mod:`.policy`: :class:`SafePretensionPolicy`, safe pretension / latch / following and the
  bounded targets, pure (an injected clock, no threads, no bus);
* :mod:`.reporting`: the diagnostics log; :mod:`.status`: phase and status;
* :mod:`.config`, :mod:`.drive`, :mod:`.cia402`, :mod:`.monitoring`, :mod:`.errors`,
  :mod:`.diagnostics`: configuration, the node and drive records, CiA 402, the published
  state, errors and events.
"""
from .bridge import BridgePhase, BridgeStatus, CanopenBridge, open_bus
from .cia402 import Cia402State
from .config import BridgeConfig, ObjectSource, WinchConfig, bridge_config_from_params
from .diagnostics import DiagnosticEvent, DiagnosticLevel
from .drive import WinchDriveState
from .errors import BridgeError, BridgeStateError, BringUpCancelled, BringUpError, CommandError
from .policy import SafePretensionPolicy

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
    "SafePretensionPolicy",
]
