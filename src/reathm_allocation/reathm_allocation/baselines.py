"""Reference force allocators, for comparison with ForceAllocator only (tests and bench).

* pseudoinverse_allocation: the allocation used in C-2 section 2.2, "the pseudoinverse (about
  the desired pretension line forces) ... without violating these constraints": the
  least-squares correction f = f_p + W^+ (w_ref - W f_p), then clipped to [f_min, f_max]
  (clipping breaks W f = w_ref and makes f non-smooth where it is active).
* QuadraticProgramAllocator: the 2-norm formulation that J-1 contrasts with (5),
  min |f - f_p|^2 s.t. W f = w_ref, f_min <= f <= f_max, solved by OSQP (warm-started,
  solution polishing on). f* is continuous but only piecewise linear in (W, w_ref): its
  derivative jumps where a bound becomes active.
* SlsqpAllocator: scipy's SLSQP on exactly the cost (5) and constraints of ForceAllocator,
  the general-purpose solver the bench measures against.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse
from scipy.optimize import minimize

from reathm_allocation.allocation import AllocationInputError, ForceAllocator

__all__ = ["pseudoinverse_allocation", "BaselineSolution", "QuadraticProgramAllocator",
           "SlsqpAllocator"]


def _check_problem(W, w_ref) -> tuple[np.ndarray, np.ndarray]:
    W = np.asarray(W, dtype=float)
    w_ref = np.asarray(w_ref, dtype=float)
    if W.ndim != 2 or W.shape[1] <= W.shape[0]:
        raise AllocationInputError(f"W must have shape (m, n) with n > m, got {W.shape}")
    if w_ref.shape != (W.shape[0],):
        raise AllocationInputError(f"w_ref must have shape ({W.shape[0]},), got {w_ref.shape}")
    if not (np.isfinite(W).all() and np.isfinite(w_ref).all()):
        raise AllocationInputError("W and w_ref must be finite")
    return W, w_ref


def pseudoinverse_allocation(W, w_ref, pretension, f_min, f_max) -> np.ndarray:
    """C-2: f = clip(f_p + W^+ (w_ref - W f_p), f_min, f_max), shape (n,)."""
    W, w_ref = _check_problem(W, w_ref)
    cable_count = W.shape[1]
    pretension = np.broadcast_to(np.asarray(pretension, dtype=float), (cable_count,))
    forces = pretension + np.linalg.pinv(W) @ (w_ref - W @ pretension)
    return np.clip(forces, f_min, f_max)


@dataclass(frozen=True)
class BaselineSolution:
    forces: np.ndarray
    iterations: int
    feasible: bool
    status: str


class QuadraticProgramAllocator:
    """min |f - f_p|^2 s.t. W f = w_ref, f_min <= f <= f_max with OSQP; one OSQP workspace is
    set up on the first call and then updated (W values, w_ref) and warm-started."""

    def __init__(self, f_min, f_max, f_pref, *, tolerance: float = 1e-8):
        self._force_min = np.asarray(f_min, dtype=float)
        self._force_max = np.asarray(f_max, dtype=float)
        self._force_preferred = np.asarray(f_pref, dtype=float)
        self._tolerance = tolerance
        self._solver = None
        self._shape = None

    def _setup(self, W: np.ndarray) -> None:
        dof_count, cable_count = W.shape
        # Constraint matrix [W; I] with a fixed dense-block sparsity pattern (column-major).
        indptr = np.arange(cable_count + 1) * (dof_count + 1)
        indices = np.concatenate([np.r_[np.arange(dof_count), dof_count + column]
                                  for column in range(cable_count)])
        self._constraint = scipy.sparse.csc_matrix(
            (np.ones(indices.shape[0]), indices, indptr),
            shape=(dof_count + cable_count, cable_count))
        self._lower = np.concatenate([np.zeros(dof_count),
                                      np.broadcast_to(self._force_min, (cable_count,))])
        self._upper = np.concatenate([np.zeros(dof_count),
                                      np.broadcast_to(self._force_max, (cable_count,))])
        self._preferred = np.broadcast_to(self._force_preferred, (cable_count,)).astype(float)
        hessian = scipy.sparse.csc_matrix(2.0 * np.eye(cable_count))
        self._solver = osqp.OSQP()
        self._solver.setup(hessian, -2.0 * self._preferred, self._values(W), self._lower,
                           self._upper, verbose=False, polishing=True, eps_abs=self._tolerance,
                           eps_rel=self._tolerance, max_iter=20000)
        self._shape = W.shape

    def _values(self, W: np.ndarray) -> scipy.sparse.csc_matrix:
        dof_count, cable_count = W.shape
        data = np.empty((cable_count, dof_count + 1))
        data[:, :dof_count] = W.T
        data[:, dof_count] = 1.0
        matrix = self._constraint.copy()
        matrix.data = data.ravel()
        return matrix

    def solve(self, W, w_ref) -> BaselineSolution:
        W, w_ref = _check_problem(W, w_ref)
        dof_count = W.shape[0]
        if self._solver is None or self._shape != W.shape:
            self._setup(W)
        self._lower[:dof_count] = w_ref
        self._upper[:dof_count] = w_ref
        self._solver.update(Ax=self._values(W).data, l=self._lower, u=self._upper)
        result = self._solver.solve(raise_error=False)
        solved = result.info.status_val in (osqp.SolverStatus.OSQP_SOLVED,
                                            osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
        if solved:
            forces = np.clip(result.x, self._lower[dof_count:], self._upper[dof_count:])
        else:
            forces = np.clip(self._preferred, self._lower[dof_count:], self._upper[dof_count:])
        return BaselineSolution(forces=forces, iterations=int(result.info.iter),
                                feasible=bool(solved), status=str(result.info.status))


class SlsqpAllocator:
    """scipy.optimize SLSQP on the cost (5) of ``allocator`` with W f = w_ref and the bounds
    (tightened by ``margin`` so that the log barriers stay finite), analytic gradients."""

    def __init__(self, allocator: ForceAllocator, *, tolerance: float = 1e-10,
                 margin: float = 1e-9):
        if allocator.slacked:
            raise AllocationInputError("SlsqpAllocator reproduces the standard version only")
        self._allocator = allocator
        self._tolerance = tolerance
        self._margin = margin

    def solve(self, W, w_ref, warm_start=None) -> BaselineSolution:
        W, w_ref = _check_problem(W, w_ref)
        cables = self._allocator.cable_parameters(W.shape[1])
        span = cables.force_max - cables.force_min
        bounds = list(zip(cables.force_min + self._margin * span,
                          cables.force_max - self._margin * span))
        start = cables.start if warm_start is None else np.clip(
            np.asarray(warm_start, dtype=float), [b[0] for b in bounds], [b[1] for b in bounds])
        result = minimize(
            self._allocator.cable_cost, start, jac=self._allocator.cable_cost_gradient,
            method="SLSQP", bounds=bounds,
            constraints=[{"type": "eq", "fun": lambda f: W @ f - w_ref, "jac": lambda f: W}],
            options={"ftol": self._tolerance, "maxiter": 200})
        forces = np.clip(result.x, cables.force_min, cables.force_max)
        feasible = bool(result.success
                        and np.max(np.abs(W @ forces - w_ref)) <= self._allocator.load_tolerance)
        return BaselineSolution(forces=forces, iterations=int(result.nit), feasible=feasible,
                                status=str(result.message))
