"""force_allocation: w_ref and pose -> cable forces f_c (thesis eq. 2.7, J-2 eq. 5), through
reathm_allocation.stamped.StampedAllocator.

Subscribes /reathm/platform/pose and /reathm/load/reference; publishes /reathm/cables/target
(stamped with the stamp of w_ref, i.e. of the pose behind it) and one
/reathm/allocation/status per solve. W(eta) is built from the pose carrying the same stamp as
w_ref when it is at hand. The solver is warm-started from the previous converged solution.
Rejected input (non-finite pose or w_ref, a zero-length cable) publishes no forces, so the
winch controllers see f_c go stale and hold their safe pretension; it is reported.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node

from reathm_allocation.config import allocator_from_params
from reathm_allocation.stamped import RejectedInput, StampedAllocator
from reathm_common import wire
from reathm_common.rig import DOF_NAMES, rig_from_params
from reathm_common.ros import (
    ERROR, OK, WARN, Diagnostics, HopTiming, recorded_parameters, check_node_parameters,
    create_wire_publisher, create_wire_subscription, pose_from_message, run_node, stamp_to_seconds,
    wrench_from_message,
)
from reathm_msgs.msg import AllocationStatus, CableForces


def _stamp_key(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class ForceAllocationNode(Node):
    def __init__(self, **node_options) -> None:
        super().__init__("force_allocation", automatically_declare_parameters_from_overrides=True,
                         **node_options)
        params = recorded_parameters(self)
        self._rig = rig_from_params(params)
        self._allocation = StampedAllocator(allocator_from_params(params, self._rig), self._rig)
        check_node_parameters(self, params, owned=("rig", "allocation"))
        self._dof_names = [DOF_NAMES[i] for i in self._rig.controlled_dofs]
        self._counts = {"solves": 0, "rejected": 0, "not_converged": 0, "slacked": 0}
        self._diagnostics = Diagnostics(self, "force allocation")
        self._forces_publisher = create_wire_publisher(self, CableForces, "cables/target")
        self._status_publisher = create_wire_publisher(self, AllocationStatus,
                                                       "allocation/status", deferred=True)
        self._cable_names = tuple(self._rig.cable_names)
        self._timing = HopTiming()
        self._diagnostics.add_values_source("hop_", self._timing.summary)
        create_wire_subscription(self, PoseStamped, "platform/pose", wire.decode_pose_stamped,
                                 self._on_pose, self._on_malformed)
        create_wire_subscription(self, WrenchStamped, "load/reference",
                                 wire.decode_wrench_stamped, self._on_reference,
                                 self._on_malformed)
        self._diagnostics.report(OK, "waiting for pose and w_ref", self._counts)

    def _on_malformed(self, reason: str) -> None:
        self._counts["rejected"] += 1
        self._diagnostics.report(ERROR, f"input rejected, no forces published: {reason}",
                                 self._counts)

    def _on_pose(self, message: wire.PoseStamped) -> None:
        try:
            self._allocation.push_pose(_stamp_key(message.header.stamp),
                                       pose_from_message(message))
        except RejectedInput as error:
            self._reject(message.header, str(error))

    def _on_reference(self, message: wire.WrenchStamped) -> None:
        self._timing.begin(stamp_to_seconds(message.header.stamp))
        if not self._allocation.has_pose:
            self._diagnostics.report(WARN, "w_ref received before any pose: not allocated")
            return
        try:
            result = self._allocation.allocate(_stamp_key(message.header.stamp),
                                               wrench_from_message(message))
        except RejectedInput as error:
            self._reject(message.header, str(error))
            return
        except ValueError as error:     # a zero-length cable: W(eta) undefined
            self._reject(message.header, f"allocation impossible: {error}")
            return
        solution = result.solution
        self._counts["solves"] += 1
        if not solution.converged:
            self._counts["not_converged"] += 1
        if solution.slack_active:
            self._counts["slacked"] += 1
        self._timing.core_done()
        self._forces_publisher.publish(wire.encode_cable_forces(
            message.header, self._cable_names, solution.forces.tolist()))
        self._timing.published()
        self._status_publisher.publish_encoded(lambda: wire.encode_allocation_status(
            message.header, feasible=bool(solution.feasible),
            slack_active=bool(solution.slack_active), converged=bool(solution.converged),
            fallback=not solution.converged, iterations=int(solution.iterations),
            solve_time=float(result.solve_time), cost=float(solution.cost),
            dof_names=self._dof_names, load_reference=result.reference.tolist(),
            load_error=solution.load_error.tolist(),
            message="" if solution.converged and not solution.slack_active else solution.status))
        if solution.slack_active:
            self._diagnostics.report(WARN, "w_ref infeasible: slack in use", self._counts)
        elif not solution.converged:
            self._diagnostics.report(WARN, f"solver did not converge ({solution.status})",
                                     self._counts)
        else:
            self._diagnostics.report(OK, "allocating", self._counts)

    def _reject(self, header, reason: str) -> None:
        self._counts["rejected"] += 1
        self._status_publisher.publish(wire.encode_allocation_status(
            header, feasible=False, slack_active=False, converged=False, fallback=True,
            iterations=0, solve_time=0.0, cost=0.0, dof_names=self._dof_names,
            load_reference=(), load_error=(), message=reason))
        self._diagnostics.report(ERROR, f"input rejected, no forces published: {reason}",
                                 self._counts)


def main(args: list[str] | None = None) -> int:
    return run_node(ForceAllocationNode, args)


if __name__ == "__main__":
    sys.exit(main())
