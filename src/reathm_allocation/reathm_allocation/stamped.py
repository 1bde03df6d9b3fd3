"""Force allocation on the loop's stamped streams: w_ref and the pose behind it -> f_c (thesis
eq. 2.7 with W(eta) of eq. 2.4, J-2 eq. (5)). The core of the force_allocation node and of the
in-process loop (reathm_sim.hybrid_loop).

Every stamp in the loop is the acquisition time of the pose that started the chain, so w_ref
carries the stamp of the pose the numerical substructure saw. W(eta) is built from that very
pose when it is still held (the last :data:`POSE_MEMORY` poses), else from the latest one. The
solver is warm-started from the previous converged solution.

Typical use::

    stamped = StampedAllocator(allocator_from_params(params, rig), rig)
    stamped.push_pose(stamp, pose)                  # every pose sample
    result = stamped.allocate(stamp, load_reference)  # every w_ref (6 components)
    result.solution.forces                          # f_c, N, in rig order
"""
from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from reathm_allocation.allocation import AllocationSolution, ForceAllocator
from reathm_allocation.kinematics import StructureMatrix
from reathm_common.rig import Rig

__all__ = ["POSE_MEMORY", "RejectedInput", "StampedAllocation", "StampedAllocator"]

#: Poses kept to match the stamps of w_ref (0.3 s at 200 Hz).
POSE_MEMORY = 64


class RejectedInput(ValueError):
    """A pose or w_ref that is not finite, or w_ref before any pose: nothing is allocated."""


@dataclass(frozen=True)
class StampedAllocation:
    """One allocation: the solution, w_ref in the controlled DOFs, the time W(eta) and the
    solve took (s), and whether W came from the pose of w_ref's own stamp."""

    solution: AllocationSolution
    reference: np.ndarray
    solve_time: float
    matched_pose: bool


class StampedAllocator:
    """Matches w_ref to its pose by stamp and allocates it (module docstring).

    Args:
        allocator: the force allocation (J-2 eq. (5), standard or slacked).
        rig: exit points, anchors and controlled DOFs.
        pose_memory: poses kept for matching (>= 1).
    """

    def __init__(self, allocator: ForceAllocator, rig: Rig, pose_memory: int = POSE_MEMORY):
        if isinstance(pose_memory, bool) or not isinstance(pose_memory, int) or pose_memory < 1:
            raise ValueError(f"pose_memory must be an integer >= 1, got {pose_memory!r}")
        self._allocator = allocator
        self._dofs = list(rig.controlled_dofs)
        self._structure_matrix = StructureMatrix(rig.exit_points, rig.anchors, self._dofs)
        self._memory = pose_memory
        self._poses: OrderedDict[Hashable, np.ndarray] = OrderedDict()
        self._warm_start: AllocationSolution | None = None

    @property
    def has_pose(self) -> bool:
        return bool(self._poses)

    def push_pose(self, stamp: Hashable, pose: Sequence[float] | np.ndarray) -> None:
        """Keep the pose (x, y, z, roll, pitch, yaw) acquired at ``stamp``. Raises
        RejectedInput, keeping nothing, for a pose that is not 6 finite numbers."""
        pose = np.array(pose, dtype=float)
        if pose.shape != (6,) or not all(map(math.isfinite, pose.tolist())):
            raise RejectedInput(f"non-finite pose {pose.tolist()}")
        self._poses[stamp] = pose
        self._poses.move_to_end(stamp)
        while len(self._poses) > self._memory:
            self._poses.popitem(last=False)

    def allocate(self, stamp: Hashable, load_reference: Sequence[float] | np.ndarray
                 ) -> StampedAllocation:
        """f_c for w_ref = ``load_reference`` (6 components, forces in {a}, moments about
        O^b) stamped ``stamp``. Raises RejectedInput for a w_ref that is not 6 numbers
        finite in the controlled DOFs or before any pose, and ValueError when W(eta) or the
        solve fails (a zero-length cable); the warm start is kept then."""
        full = np.asarray(load_reference, dtype=float)
        if full.shape != (6,):
            raise RejectedInput(f"w_ref must have 6 components, got shape {full.shape}")
        reference = full[self._dofs]
        if not all(map(math.isfinite, reference.tolist())):
            raise RejectedInput(f"non-finite w_ref {reference.tolist()}")
        if not self._poses:
            raise RejectedInput("w_ref before any pose")
        pose = self._poses.get(stamp)
        matched = pose is not None
        if not matched:
            pose = next(reversed(self._poses.values()))
        started = time.perf_counter()
        structure = self._structure_matrix(pose)
        solution = self._allocator.solve(structure, reference, warm_start=self._warm_start)
        solve_time = time.perf_counter() - started
        if solution.converged:
            self._warm_start = solution
        return StampedAllocation(solution, reference, solve_time, matched)
