"""The simulator nodes' handling of the experiment sequence (reathm_sim.experiment)."""
from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node

from reathm_common.ros import ERROR, OK, Diagnostics
from reathm_sim.experiment import ExperimentSequencer, Phase


def follow_sequence(node: Node, sequencer: ExperimentSequencer, diagnostics: Diagnostics,
                    sim_time: float, epoch: float, release: Callable[[], None],
                    released: str) -> None:
    """Advance the sequence to ``sim_time`` and act on a change of phase: RUNNING releases
    (``release()``) and reports the release time in ROS time (the report finds the run by it);
    FINISHED and FAILED end the node (``finished``; ``exit_code`` 1 when the loop never
    closed)."""
    before = sequencer.phase
    phase = sequencer.update(sim_time)
    if phase is before:
        return
    if phase is Phase.RUNNING:
        release()
        diagnostics.report(OK, released, {"phase": phase.value,
                                          "release_time": f"{epoch + sequencer.release_time:.6f}"})
    elif phase is Phase.FINISHED:
        diagnostics.report(OK, "experiment finished", {"phase": phase.value})
        node.finished = True
    elif phase is Phase.FAILED:
        diagnostics.report(ERROR, "the loop never closed: every winch must receive normal "
                           "commands", {"phase": phase.value})
        node.finished, node.exit_code = True, 1
