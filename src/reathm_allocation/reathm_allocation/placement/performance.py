"""The configuration performance measure c_p(eta) of J-2 eq. (8) and the global measure of eq. (7).

At each pose, f'* is the optimal allocation (J-2 eq. (4) with the cost (5)) for w_ref = 0, and

    c_p = kappa_g (g(f'*) - g(f_0))                        c_pg, tension distribution
        + sum_i | kappa_1[i] d f'* / d w_ref[i] |_1        c_p1, load vector sensitivity
        + sum_i | kappa_2[i] d f'* / d eta[i] |_1          c_p2, motion sensitivity
        + sum_i | kappa_3[i] (d W / d eta[i]) f'* |_1      c_p3, kinematic mapping sensitivity

over the m controlled DOFs (eta[i] the controlled pose coordinates), the sensitivities from the
KKT system (J-2 Appendix A, reathm_allocation.sensitivity) and dW/deta from (A4)-(A5)
(reathm_allocation.kinematics). Since every kappa is >= 0, |kappa x|_1 = kappa |x|_1 and c_p is
linear in the weights: c_p = kappa . T with the weight-free *terms*

    T = [g(f'*) - g(f_0), |df/dw_1|_1 .. |df/dw_m|_1, |df/deta_1|_1 .. , |dW/deta_1 f|_1 .. ]

(length 1 + 3m). The terms are computed once per pose and shared by every prioritisation;
the global measure (7) k = (1/K) sum_i c_p(eta_i) = kappa . mean(T) over the K equal cells.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reathm_allocation.allocation import AllocationSolution, ForceAllocator
from reathm_allocation.kinematics import structure_matrix_with_derivatives
from reathm_allocation.placement.spec import PerformanceWeights, PlacementProblem, full_pose
from reathm_allocation.sensitivity import allocation_sensitivities

__all__ = [
    "AllocationFailure",
    "PoseCostTerms",
    "pose_cost_terms",
    "weighted_terms",
    "performance_measure",
    "global_measure",
    "workspace_terms",
]


class AllocationFailure(ValueError):
    """f'* could not be found at a pose (w_ref = 0 not strictly allocatable there)."""


@dataclass(frozen=True)
class PoseCostTerms:
    """The weight-free terms of J-2 eq. (8) at one pose (module docstring)."""

    cost_excess: float              # g(f'*) - g(f_0)
    wrench: np.ndarray              # |d f'*/d w_ref[i]|_1, (m,)
    motion: np.ndarray              # |d f'*/d eta[i]|_1, (m,)
    kinematic: np.ndarray           # |(dW/d eta[i]) f'*|_1, (m,)

    def stacked(self) -> np.ndarray:
        """T of the module docstring, (1 + 3m,)."""
        return np.concatenate([[self.cost_excess], self.wrench, self.motion, self.kinematic])

    @classmethod
    def from_stacked(cls, terms: np.ndarray) -> "PoseCostTerms":
        terms = np.asarray(terms, dtype=float)
        dof_count = (terms.shape[0] - 1) // 3
        return cls(float(terms[0]), terms[1:1 + dof_count], terms[1 + dof_count:1 + 2 * dof_count],
                   terms[1 + 2 * dof_count:])


def pose_cost_terms(allocator: ForceAllocator, W: np.ndarray, structure_derivatives: np.ndarray,
                    preferred_cost: float,
                    warm_start=None) -> tuple[PoseCostTerms, AllocationSolution]:
    """The terms of eq. (8) at a pose from W (m, n) and dW/deta (m pose DOFs, (m, m, n)).

    preferred_cost: g(f_0). Raises AllocationFailure when f'* is not found (also cold)."""
    zero = np.zeros(W.shape[0])
    solution = allocator.solve(W, zero, warm_start=warm_start)
    if not (solution.converged and solution.feasible) and warm_start is not None:
        solution = allocator.solve(W, zero)
    if not (solution.converged and solution.feasible):
        raise AllocationFailure(f"the force allocation at w_ref = 0 did not converge "
                                f"(status '{solution.status}')")
    sensitivities = allocation_sensitivities(allocator, solution, W, structure_derivatives)
    terms = PoseCostTerms(
        cost_excess=solution.cost - preferred_cost,
        wrench=np.abs(sensitivities.wrench).sum(axis=0),
        motion=np.abs(sensitivities.pose).sum(axis=0),
        kinematic=np.abs(sensitivities.kinematic).sum(axis=0))
    return terms, solution


def weighted_terms(terms: np.ndarray, weights: PerformanceWeights) -> np.ndarray:
    """(c_pg, c_p1, c_p2, c_p3) of eq. (8) from stacked terms (..., 1 + 3m); returns (..., 4)."""
    terms = np.asarray(terms, dtype=float)
    dof_count = weights.kappa_1.shape[0]
    if terms.shape[-1] != 1 + 3 * dof_count:
        raise ValueError(f"terms have {terms.shape[-1]} entries, "
                         f"the weights expect 1 + 3m = {1 + 3 * dof_count}")
    blocks = [weights.kappa_g * terms[..., 0]]
    for index, kappa in enumerate((weights.kappa_1, weights.kappa_2, weights.kappa_3)):
        start = 1 + index * dof_count
        blocks.append(terms[..., start:start + dof_count] @ kappa)
    return np.stack(blocks, axis=-1)


def performance_measure(terms: np.ndarray, weights: PerformanceWeights) -> np.ndarray:
    """c_p(eta) of eq. (8) from stacked terms (..., 1 + 3m)."""
    return weighted_terms(terms, weights).sum(axis=-1)


def global_measure(pose_measures: np.ndarray) -> float:
    """k of eq. (7): (1/K) sum_i c_p(eta_i) over the K equal cells of N_req."""
    pose_measures = np.asarray(pose_measures, dtype=float)
    if pose_measures.size == 0:
        raise ValueError(
            "the global performance measure needs at least one workspace cell (K >= 1)")
    return float(pose_measures.mean())


def workspace_terms(problem: PlacementProblem, exit_points: np.ndarray, poses: np.ndarray,
                    allocator: ForceAllocator | None = None) -> np.ndarray:
    """The stacked terms T at each (x, y, yaw) pose, (P, 1 + 3m), warm-starting the
    allocation along the (serpentine) pose order. Raises AllocationFailure naming the pose and
    reathm_allocation.kinematics.KinematicsError at a zero-length cable."""
    if allocator is None:
        allocator = problem.cost.allocator(problem.search.allocation_tolerance)
    preferred_cost = allocator.cable_cost(problem.cost.preferred_force)
    dofs = problem.dof_indices
    terms = np.empty((len(poses), 1 + 3 * problem.dof_count))
    solution = None
    for index, pose in enumerate(poses):
        W, derivatives = structure_matrix_with_derivatives(full_pose(pose), exit_points,
                                                           problem.anchors, dofs, dofs)
        try:
            pose_terms, solution = pose_cost_terms(allocator, W, derivatives, preferred_cost,
                                                   solution)
        except AllocationFailure as failure:
            raise AllocationFailure(
                f"{failure} at pose (x, y, yaw) = {np.round(pose, 4).tolist()}") from None
        terms[index] = pose_terms.stacked()
    return terms
