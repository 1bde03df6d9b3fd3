"""Errors of the CANopen bridge; each names the winch or node and the step that failed."""
from __future__ import annotations

__all__ = ["BridgeError", "BringUpError", "BridgeStateError", "CommandError"]


class BridgeError(RuntimeError):
    """Something went wrong on the bus or with a drive."""


class BringUpError(BridgeError):
    """A bring-up (or recovery) step of one node failed.

    ``winch`` is the winch whose drive it is (None for a sensor node), ``node_id`` the CANopen
    node and ``step`` the step, e.g. "enable operation" or "SDO write 0x1017 heartbeat".
    """

    def __init__(self, winch: str | None, node_id: int, step: str, detail: str):
        who = f"{winch} (node {node_id})" if winch else f"node {node_id}"
        super().__init__(f"{who}: bring-up step '{step}' failed: {detail}")
        self.winch = winch
        self.node_id = node_id
        self.step = step
        self.detail = detail


class BridgeStateError(BridgeError):
    """The call does not fit the bridge's phase (e.g. start() while running)."""


class CommandError(ValueError):
    """A shaft angle command was rejected (unknown winch, not a finite number, out of range)."""

    def __init__(self, winch: str, problem: str):
        super().__init__(f"command for '{winch}': {problem}")
        self.winch = winch
        self.problem = problem
