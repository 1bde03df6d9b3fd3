"""numerical_substructure: pose -> numerically computed load w_I (the model that
numerical.mooring.model selects; linear: C-2 eq. 1, optional eq. 13).

Subscribes /reathm/platform/pose, publishes /reathm/load/numerical stamped with the pose's
stamp. The model is stepped at each pose (reathm_numerical.substructure.SubstructureStepper:
started at the first, velocity by finite difference over pose intervals up to five pose
periods of ``load_reference.sample_period``, reathm_numerical.config.velocity_gap_from_params).
A non-finite pose, or one not stamped later than the previous, is rejected and reported; no
load is published for it. A model that fails at run time (MoorDyn diverging or giving NaN:
reathm_numerical.substructure_errors.SubstructureModelFailure) is reported as an error and
publishes nothing from then on: the winch controllers' force targets go stale and they hold
safe pretension; the node keeps running.

Checkpoints (``numerical.checkpoint.*``, reathm_numerical.config; issue 11): the stepper's
state (the model's, MoorDyn's ``Serialize`` included, and the velocity estimate's) is taken
in the pose callback after the load is published, at the first pose and then whenever
``interval`` of pose time has passed since the last, and at shutdown (so a stopped node
resumes where it stopped, a killed one at most one interval back). The callback only takes
the snapshot (0.4-0.6 ms median for the barge's MoorDyn chains); a thread of its own writes
the file (reathm_numerical.checkpoint_file.CheckpointWriter: pickling, checksum, the flush to
disk and the atomic rename, 5-30 ms, stay off the loop). The last save is on /diagnostics
(``checkpoint_*`` values); a failed save is a WARN, and the node goes on. With ``resume:
true`` the node restores the file at start-up, before it subscribes: it then refuses poses
stamped at or before the checkpoint's last pose (as the stepper refuses any old stamp) and
continues the mooring's state from there. A missing file is a WARN and a fresh start; a file
that cannot be used (truncated, corrupt, of another configuration or format version) stops
the node at start-up with a configuration error naming the file.
"""
from __future__ import annotations

import sys
import time as wall_clock

from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node

from reathm_common import wire
from reathm_common.params import ParameterError
from reathm_common.ros import (
    ERROR, OK, WARN, Diagnostics, HopTiming, recorded_parameters, check_node_parameters,
    create_wire_publisher, create_wire_subscription, pose_from_message, run_node, stamp_to_seconds,
    wrench_bytes,
)
from reathm_numerical.checkpoint_file import (
    CheckpointFileError, CheckpointSave, CheckpointWriter, resume_stepper,
)
from reathm_numerical.config import (
    CHECKPOINT_PATH_KEY, checkpoint_settings_from_params, substructure_stepper_from_params,
)
from reathm_numerical.substructure_errors import SubstructureModelFailure

#: s of pose time: a save is due this much before a whole interval (stamps are rounded to ns).
_INTERVAL_TOLERANCE = 1e-6
#: s, how often the checkpoint values are refreshed between poses.
_VALUES_REFRESH_PERIOD = 0.5
#: s, the longest the node waits at shutdown for its last checkpoint to be written.
_SHUTDOWN_WRITE_TIMEOUT = 10.0


class NumericalSubstructureNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("numerical_substructure",
                         automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        self._substructure = substructure_stepper_from_params(params)
        self._checkpoints = checkpoint_settings_from_params(params)
        check_node_parameters(self, params, owned=("numerical",))
        resumed_time, missing = self._resume()
        self._diagnostics = Diagnostics(self, "numerical substructure")
        self._writer: CheckpointWriter | None = None
        self._last_checkpoint_time = resumed_time
        self._snapshot_seconds = 0.0
        self._snapshot_error: str | None = None
        self._reported_save: CheckpointSave | None = None
        if self._checkpoints is not None:
            self._writer = CheckpointWriter(self._checkpoints.path, self._checkpoints.model,
                                            self._checkpoints.configuration)
        self._publisher = create_wire_publisher(self, WrenchStamped, "load/numerical")
        self._timing = HopTiming()
        self._diagnostics.add_values_source("hop_", self._timing.summary)
        create_wire_subscription(self, PoseStamped, "platform/pose", wire.decode_pose_stamped,
                                 self._on_pose, self._on_malformed)
        if self._writer is not None:
            self.create_timer(_VALUES_REFRESH_PERIOD, self._refresh_checkpoint_values)
        self._rejected = 0
        self._failed = 0
        values = {"rejected": 0}
        if self._checkpoints is None:
            self._diagnostics.report(OK, "waiting for poses", values)
            return
        values |= {"checkpoint_file": self._checkpoints.path,
                   "checkpoint_resumed_from": "none" if resumed_time is None
                   else f"{resumed_time:.6f}"}
        if missing:
            self._diagnostics.report(WARN, f"resume asked but there is no checkpoint "
                                           f"{self._checkpoints.path}: started fresh", values)
        elif resumed_time is not None:
            self._diagnostics.report(OK, f"resumed from {self._checkpoints.path} at pose time "
                                         f"{resumed_time:.6f} s; waiting for later poses",
                                     values)
        else:
            self._diagnostics.report(OK, "waiting for poses", values)

    def _resume(self) -> tuple[float | None, bool]:
        """(the restored checkpoint's pose time or None, whether resume found no file).
        ParameterError naming numerical.checkpoint.path for a file that cannot be used."""
        settings = self._checkpoints
        if settings is None or not settings.resume:
            return None, False
        try:
            snapshot = resume_stepper(self._substructure, settings)
        except CheckpointFileError as error:
            raise ParameterError(CHECKPOINT_PATH_KEY, str(error)) from None
        if snapshot is None:
            return None, True
        return snapshot.last_time, False

    def _on_malformed(self, reason: str) -> None:
        self._rejected += 1
        self._diagnostics.report(ERROR, f"pose rejected: {reason}", {"rejected": self._rejected})

    def _on_pose(self, message: wire.PoseStamped) -> None:
        stamp = stamp_to_seconds(message.header.stamp)
        self._timing.begin(stamp)
        try:
            load = self._substructure.push(stamp, pose_from_message(message))
        except ValueError as error:
            self._rejected += 1
            self._diagnostics.report(ERROR, f"pose rejected: {error}",
                                     {"rejected": self._rejected})
            return
        except SubstructureModelFailure as error:
            self._failed += 1
            self._diagnostics.report(ERROR, f"numerical model failed, no w_I: {error}",
                                     {"failed_poses": self._failed})
            return
        self._timing.core_done()
        self._publisher.publish(wrench_bytes(load, message.header))
        self._timing.published()
        if self._writer is None:
            self._diagnostics.report(OK, "computing w_I")
            return
        self._checkpoint_if_due(stamp)
        self._report_checkpoints()

    # ------------------------------------------------------------------ checkpoints
    def _checkpoint_if_due(self, stamp: float) -> None:
        """Hand the writer a snapshot at the first pose and once ``interval`` of pose time
        has passed since the last (the node's module docstring)."""
        last = self._last_checkpoint_time
        if last is not None and stamp - last < self._checkpoints.interval - _INTERVAL_TOLERANCE:
            return
        self._last_checkpoint_time = stamp
        started = wall_clock.perf_counter()
        try:
            snapshot = self._substructure.checkpoint()
        except Exception as error:     # MoorDyn's Serialize failing: a WARN, not a crash
            self._snapshot_error = f"no snapshot at {stamp:.6f} s: {type(error).__name__}: " \
                                   f"{error}"
            return                     # tried again an interval later
        self._snapshot_seconds = wall_clock.perf_counter() - started
        self._snapshot_error = None
        self._writer.submit(snapshot)

    def _checkpoint_values(self) -> dict | None:
        """The checkpoint values of /diagnostics when a save ended since they were last
        given, else None."""
        outcome = self._writer.last
        if outcome is self._reported_save:
            return None
        self._reported_save = outcome
        saved = self._writer.last_saved
        return {"checkpoint_saves": self._writer.saves,
                "checkpoint_failures": self._writer.failures,
                "checkpoint_saved_at": "none" if saved is None else f"{saved.time:.6f}",
                "checkpoint_bytes": 0 if saved is None else saved.size,
                "checkpoint_write_ms": f"{outcome.seconds * 1e3:.2f}",
                "checkpoint_snapshot_ms": f"{self._snapshot_seconds * 1e3:.3f}"}

    def _checkpoint_error(self) -> str | None:
        outcome = self._writer.last
        return self._snapshot_error or (outcome.error if outcome is not None else None)

    def _report_checkpoints(self) -> None:
        """After a pose: OK, or WARN while the latest save failed; the values when a save
        ended."""
        values, error = self._checkpoint_values(), self._checkpoint_error()
        if error is not None:
            self._diagnostics.report(WARN, f"computing w_I; checkpoint not saved: {error}",
                                     values)
        else:
            self._diagnostics.report(OK, "computing w_I", values)

    def _refresh_checkpoint_values(self) -> None:
        """Timer: a save that ends after the last pose is reported without waiting for the
        next (a failed one as a WARN unless something worse is reported)."""
        if self._writer is None:
            return
        values = self._checkpoint_values()
        if values is None:
            return
        error = self._checkpoint_error()
        if error is not None and self._diagnostics.level == OK:
            self._diagnostics.report(WARN, f"checkpoint not saved: {error}", values)
        else:
            self._diagnostics.update_values(values)

    def destroy_node(self) -> None:
        """Save the state of the last pose (unless saved already or the model failed), wait
        for the writer, then destroy the node."""
        writer, self._writer = getattr(self, "_writer", None), None
        if writer is not None:
            last_time = self._substructure.last_time
            if last_time is not None and last_time != self._last_checkpoint_time:
                try:
                    writer.submit(self._substructure.checkpoint())
                    self._last_checkpoint_time = last_time
                except Exception as error:   # a failed model (or Serialize): keep the last
                    self.get_logger().warning(f"no checkpoint at shutdown: {error}")
            if not writer.close(_SHUTDOWN_WRITE_TIMEOUT):
                self.get_logger().warning(f"checkpoint {writer.path} still being written at "
                                          f"shutdown after {_SHUTDOWN_WRITE_TIMEOUT:g} s")
            elif writer.last is not None and writer.last.error is not None:
                self.get_logger().warning(f"checkpoint not saved: {writer.last.error}")
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(NumericalSubstructureNode, args)


if __name__ == "__main__":
    sys.exit(main())
