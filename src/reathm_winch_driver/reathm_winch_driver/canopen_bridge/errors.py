"""Errors of the CANopen bridge; each names the winch or node and the step that failed."""
from __future__ import annotations

__all__ = ["BridgeError", "BringUpError", "BringUpCancelled", "BridgeStateError",
           "CommandError"]


def _node_label(winch: str | None, node_id: int | None) -> str:
    """How a message names a node: ``"<winch> (node <id>)"`` for a winch's drive, else
    ``"node <id>"``."""
    return f"{winch} (node {node_id})" if winch else f"node {node_id}"


class BridgeError(RuntimeError):
    """Something went wrong on the bus or with a drive."""


class BringUpError(BridgeError):
    """A bring-up (or recovery) step of one node failed.

    ``winch`` is the winch whose drive it is (None for a sensor node), ``node_id`` the CANopen
    node and ``step`` the step, e.g. "enable operation" or "SDO write 0x1017 heartbeat".
    """

    def __init__(self, winch: str | None, node_id: int, step: str, detail: str):
        super().__init__(f"{_node_label(winch, node_id)}: bring-up step '{step}' failed: "
                         f"{detail}")
        self.winch = winch
        self.node_id = node_id
        self.step = step
        self.detail = detail


class BringUpCancelled(BridgeError):
    """start() or recover() gave up because stop() was called meanwhile: no drive is to blame.

    ``winch``, ``node_id`` and ``step`` say where the bring-up was (None when between steps).
    """

    def __init__(self, reason: str, winch: str | None = None, node_id: int | None = None,
                 step: str | None = None):
        where = ""
        if step is not None:
            where = f" before step '{step}' of {_node_label(winch, node_id)}"
        super().__init__(f"bring-up stopped{where}: {reason}")
        self.reason = reason
        self.winch = winch
        self.node_id = node_id
        self.step = step


class BridgeStateError(BridgeError):
    """The call does not fit the bridge's phase (e.g. start() while running)."""


class CommandError(ValueError):
    """A shaft angle command was rejected (unknown winch, not a finite number, out of range)."""

    def __init__(self, winch: str, problem: str):
        super().__init__(f"command for '{winch}': {problem}")
        self.winch = winch
        self.problem = problem
