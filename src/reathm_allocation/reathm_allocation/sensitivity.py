"""Sensitivities of the optimal cable forces f* (J-2 Appendix A, eqs. (A1)-(A3)).

At a KKT point z = (f*, [s*], lambda) of the allocation problem, C(z; p) = 0 (J-2 eq. (A1)) and
the implicit function theorem gives dz/dp = -(dC/dz)^-1 dC/dp (eq. (A2)). Two sign slips in
the printed appendix cancel for w_ref: (A2) writes H^-1 for -(dC/dz)^-1 although H is dC/dz,
and (A3) writes [0; -d_i] with d_i = -e_i for dC/dw_ref[i], which is [0; -e_i]. The signs used
here are the derived ones; J-2 Table 3 (both blocks) is reproduced with them. dC/dz is the KKT
matrix

    K = [[H_f, 0, W^T], [0, H_s, I], [W, I, 0]]    (slacked; standard: no s rows/columns)

with diagonal H_f (Hessian of eq. (5)) and H_s (Hessian of the slack cost), so a solve with K
reduces to the m x m Schur complement S = W H_f^-1 W^T (+ H_s^-1):

    K [df; ds; dlambda] = [a; 0; b]  =>  S dlambda = W H_f^-1 a - b,
                                         df = H_f^-1 (a - W^T dlambda), ds = -H_s^-1 dlambda.

Right-hand sides (eq. (A3)): for w_ref[j], dC/dw_ref[j] = [0; 0; -e_j], hence
df*/dw_ref = H_f^-1 W^T S^-1 (a weighted right inverse of W in the standard version); for a pose
DOF eta[k], dC/deta[k] = [(dW/deta[k])^T lambda; 0; (dW/deta[k]) f*]. The kinematic mapping
sensitivity of J-2 eq. (8) is (dW/deta[k]) f*, the wrench change at fixed forces.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reathm_allocation.allocation import AllocationSolution, ForceAllocator

__all__ = [
    "SensitivityError",
    "AllocationSensitivities",
    "force_sensitivity_to_wrench",
    "force_sensitivity_to_pose",
    "kinematic_sensitivity",
    "allocation_sensitivities",
]


class SensitivityError(ValueError):
    """Sensitivities requested at a point that is not a KKT point, or with mismatched shapes."""


@dataclass(frozen=True)
class AllocationSensitivities:
    """The three sensitivity blocks of J-2 Table 3 / eq. (8).

    wrench: df*/dw_ref, shape (n, m); column j = d f* / d w_ref[j].
    pose: df*/deta, shape (n, k); column j = d f* / d eta[pose_dofs[j]] (None without dW).
    kinematic: (dW/deta) f*, shape (m, k); column j = (dW/d eta[pose_dofs[j]]) f*
        (None without dW).
    """

    wrench: np.ndarray
    pose: np.ndarray | None
    kinematic: np.ndarray | None


class _KktFactor:
    """Solves K [df; ds; dlambda] = [a; 0; b] through the Cholesky factor of S."""

    def __init__(self, allocator: ForceAllocator, solution: AllocationSolution, W: np.ndarray):
        W = np.asarray(W, dtype=float)
        forces = np.asarray(solution.forces, dtype=float)
        if (W.ndim != 2 or W.shape[1] != forces.shape[0]
                or W.shape[0] != solution.multipliers.shape[0]):
            raise SensitivityError(
                f"W of shape {W.shape} does not match the solution (n = {forces.shape[0]}, "
                f"m = {solution.multipliers.shape[0]})")
        if not solution.converged:
            raise SensitivityError(
                f"sensitivities need a KKT point; the solution has status '{solution.status}'")
        self.W = W
        self.inverse_hessian = 1.0 / allocator.cable_cost_hessian(forces)
        schur = (W * self.inverse_hessian) @ W.T
        if allocator.slacked:
            self.inverse_slack_hessian = 1.0 / allocator.slack_cost_hessian(solution.slack)
            schur = schur + np.diag(self.inverse_slack_hessian)
        else:
            self.inverse_slack_hessian = None
        try:
            self.cholesky = np.linalg.cholesky(schur)
        except np.linalg.LinAlgError:
            raise SensitivityError("W H^-1 W^T is singular (W rank deficient)") from None

    def _schur_solve(self, rhs: np.ndarray) -> np.ndarray:
        lower = np.linalg.solve(self.cholesky, rhs)
        return np.linalg.solve(self.cholesky.T, lower)

    def solve(self, force_rhs: np.ndarray, constraint_rhs: np.ndarray) -> np.ndarray:
        """df for right-hand sides a (n, r) and b (m, r)."""
        scaled = force_rhs * self.inverse_hessian[:, None]
        multipliers = self._schur_solve(self.W @ scaled - constraint_rhs)
        return scaled - (self.W.T @ multipliers) * self.inverse_hessian[:, None]


def _check_derivatives(structure_derivatives: np.ndarray, W: np.ndarray) -> np.ndarray:
    derivatives = np.asarray(structure_derivatives, dtype=float)
    if derivatives.ndim != 3 or derivatives.shape[1:] != np.shape(W):
        raise SensitivityError(
            f"structure_derivatives must have shape (k, m, n) = "
            f"(k, {np.shape(W)[0]}, {np.shape(W)[1]}), "
            f"got {derivatives.shape}")
    if not np.isfinite(derivatives).all():
        raise SensitivityError("structure_derivatives contain non-finite values")
    return derivatives


def force_sensitivity_to_wrench(allocator: ForceAllocator, solution: AllocationSolution,
                                W: np.ndarray) -> np.ndarray:
    """df*/dw_ref (J-2 eqs. (A2)-(A3)), shape (n, m)."""
    factor = _KktFactor(allocator, solution, W)
    dof_count = factor.W.shape[0]
    # dz/dw_ref[j] = -K^-1 [0; -e_j]  =>  a = 0, b = e_j.
    return factor.solve(np.zeros((factor.W.shape[1], dof_count)), np.eye(dof_count))


def force_sensitivity_to_pose(allocator: ForceAllocator, solution: AllocationSolution,
                              W: np.ndarray, structure_derivatives: np.ndarray) -> np.ndarray:
    """df*/deta (J-2 eqs. (A2)-(A4)), shape (n, k), from dW/deta of shape (k, m, n)
    (kinematics.structure_matrix_with_derivatives)."""
    factor = _KktFactor(allocator, solution, W)
    derivatives = _check_derivatives(structure_derivatives, factor.W)
    # dz/deta[k] = -K^-1 [dW_k^T lambda; dW_k f*].
    force_rhs = -np.einsum("kmn,m->nk", derivatives, solution.multipliers)
    constraint_rhs = -np.einsum("kmn,n->mk", derivatives, solution.forces)
    return factor.solve(force_rhs, constraint_rhs)


def kinematic_sensitivity(solution: AllocationSolution,
                          structure_derivatives: np.ndarray) -> np.ndarray:
    """(dW/deta) f* (J-2 eq. (8), term c_p3), shape (m, k)."""
    derivatives = np.asarray(structure_derivatives, dtype=float)
    if derivatives.ndim != 3 or derivatives.shape[2] != solution.forces.shape[0]:
        raise SensitivityError(
            f"structure_derivatives must have shape (k, m, n), got {derivatives.shape}")
    return np.einsum("kmn,n->mk", derivatives, solution.forces)


def allocation_sensitivities(allocator: ForceAllocator, solution: AllocationSolution,
                             W: np.ndarray, structure_derivatives: np.ndarray | None = None
                             ) -> AllocationSensitivities:
    """All three blocks of J-2 Table 3 with one factorisation of the KKT matrix."""
    factor = _KktFactor(allocator, solution, W)
    dof_count, cable_count = factor.W.shape
    wrench = factor.solve(np.zeros((cable_count, dof_count)), np.eye(dof_count))
    if structure_derivatives is None:
        return AllocationSensitivities(wrench=wrench, pose=None, kinematic=None)
    derivatives = _check_derivatives(structure_derivatives, factor.W)
    kinematic = np.einsum("kmn,n->mk", derivatives, solution.forces)
    force_rhs = -np.einsum("kmn,m->nk", derivatives, solution.multipliers)
    pose = factor.solve(force_rhs, -kinematic)
    return AllocationSensitivities(wrench=wrench, pose=pose, kinematic=kinematic)

