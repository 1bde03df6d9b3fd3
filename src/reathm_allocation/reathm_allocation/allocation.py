"""Optimal force allocation for overconstrained CDPRs (J-1, as used in J-2): the cable forces f*
that minimise the cost (J-2 eq. (5))

    g(f) = sum_i (f_i - f0_i)^2 / alpha_i^2 - c1_i log(f_i - fmin_i) - c2_i log(fmax_i - f_i)

subject to W(eta) f = w_ref (J-2 eq. (4), thesis eq. 2.7). The log barriers keep f strictly
inside (f_min, f_max) and make f* continuously differentiable in (eta, w_ref).

Standard version: W f = w_ref exactly. Slacked version (J-1, see DESIGN.md "Force allocation"):
one slack variable per controlled DOF, [W I][f; s] = w_ref, with the smooth slack cost
kappa_j (q s_j^2 + c (sqrt(eps + s_j^2) - sqrt(eps))), so that an infeasible w_ref yields
bounded forces and the smallest load error W f - w_ref = -s, placed preferentially in the DOFs
with small weight kappa_j. The square-root term behaves like an exact (l1-like) penalty: while
|lambda_j| < kappa_j c the slack stays of order sqrt(eps).

Solver: Newton's method on the KKT conditions (J-2 eq. (A1))

    grad g(f) + W^T lambda = 0,   W f (+ s) - w_ref = 0,

started from a strictly interior point (warm start: the previous solution; cold: f_pref). The
Hessian of (5) (and of the slack cost) is diagonal, H = diag(h), so each Newton step is a
Schur-complement solve of the m x m system (W H^-1 W^T [+ H_s^-1]) lambda+ = ... by Cholesky
(LAPACK dposv), and df = -H^-1 (grad g + W^T lambda+). The slacked version works on
z = [f; s] with [W I] z = w_ref and the diagonal Hessian [h; h_s] (_SlackedWorkspace), so that
forces and slacks go through the same numpy calls.

Step length. g / min(c1, c2) is self-concordant (a quadratic plus log barriers with weights
>= 1), so with the scaled Newton decrement delta = sqrt(df^T H df / min(c1, c2)):
* delta <= 1/4: the full step is taken directly. It stays inside the bounds (each gap
  f - f_min, f_max - f shrinks by at most the factor delta, the Dikin-ellipsoid property) and
  convergence is quadratic; this is the warm-started case and needs no extra evaluation.
* otherwise: the step is cut to keep f at most 99 % of the way to either bound
  (fraction-to-boundary) and then halved until the KKT residual norm decreases (backtracking,
  as in the infeasible-start Newton method).
* the slacked version line-searches every step (its slack cost is not self-concordant), first
  from the warm start as above, then, if that is slow (a new infeasible w_ref), on the
  constraint with Armijo backtracking on the objective (ForceAllocator._solve_slacked). The
  exception is the last step: one whose decrement already passes the convergence test below
  is taken in full without evaluating the point it reaches (in phase 1 when it also stays
  within the fraction to boundary, which a scaled decrement <= 1/2 guarantees by the same
  Dikin argument: the barriers are part of h).
Every iterate is therefore strictly inside the bounds. Convergence: after a full step with
decrement delta, the decrement at the new point is at most (delta / (1 - delta))^2 (quadratic
convergence of Newton's method on self-concordant functions, which holds for the infeasible
start step too, since it also solves the quadratic model); the solver stops as soon as this
bound is <= tolerance, so the returned point is certified to tolerance without evaluating it.
With J-2's parameters a decrement d at the returned point means a force error below about
d sqrt(min c / min h) <= 4.5 d N (h >= 2/alpha^2). The slacked version uses the same test as a
heuristic (its slack cost is not self-concordant).

Fallback (iteration cap, stalled line search, singular Schur complement): solve() returns the
last accepted iterate (the start point if no step was accepted: the warm start, or f_pref
pulled inside the bounds). It is strictly inside the bounds, and every accepted step made
progress (a damped step reduces the KKT residual norm, or the slacked objective; a full step
reduces the Newton decrement quadratically). The solution then says converged=False and names
the reason in ``status`` ("iteration_limit", "stalled", "singular"); ``feasible`` says whether
that iterate still meets W f = w_ref within ``load_tolerance`` (relative to the wrench's scale
for wrenches too large for an absolute tolerance, see AllocationSolution). A converged claim is
checked the same way: a full step that misses its constraint (rounding beyond use, as with
huge finite W) is reported "singular". Whatever the (finite) input, the returned forces lie
strictly inside (f_min, f_max): the bounds must be at least MIN_RELATIVE_FORCE_RANGE x
max(|f_min|, |f_max|) apart, so that the interior is representable.

One allocator holds scratch buffers: use one instance per thread.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
# LAPACK Cholesky solve of the Schur system: ~0.8 us for m <= 6 against ~3.6 us for
# numpy.linalg.solve; info != 0 when the matrix is not positive definite.
from scipy.linalg.lapack import dposv

__all__ = [
    "AllocationInputError",
    "AllocationSolution",
    "ForceAllocator",
    "kkt_residual",
    "minimum_force_range",
    "MIN_RELATIVE_FORCE_RANGE",
    "RELATIVE_LOAD_TOLERANCE",
    "STATUS_CONVERGED",
    "STATUS_ITERATION_LIMIT",
    "STATUS_STALLED",
    "STATUS_SINGULAR",
]

#: A full Newton step was taken after which the decrement is certified <= tolerance.
STATUS_CONVERGED = "converged"
#: max_iterations Newton steps without convergence; the last iterate is returned.
STATUS_ITERATION_LIMIT = "iteration_limit"
#: No step length reduced the KKT residual (typically an infeasible w_ref in the standard
#: version); the last iterate is returned.
STATUS_STALLED = "stalled"
#: W H^-1 W^T is not positive definite (W rank deficient), a step was not finite, or a full
#: step missed its constraint beyond the load tolerance (the Schur solve lost its accuracy, as
#: for huge finite W); the last iterate is returned.
STATUS_SINGULAR = "singular"

_FAST_DECREMENT = 0.25          # full step without line search below this scaled decrement
_FRACTION_TO_BOUNDARY = 0.99
_ARMIJO = 1e-4
_BACKTRACK = 0.5
_MIN_STEP = 1e-12
_SLACK_PHASE_ONE_ITERATIONS = 8    # infeasible-start steps before the feasible restart (slacked)
_SLACK_STALL_DECREMENT = 1e-2  # decrement accepted as converged at the objective's rounding floor
_SLACK_SHARP_WIDTHS = 10.0         # slacks beyond this many sqrt(eps) may not jump across 0


_HUGE_INPUT = 1e200                # sum of squares of W and w_ref beyond which overflow may occur
#: Relative load tolerance: a solution is feasible when every |W f - w_ref|_j is within
#: max(load_tolerance, this x (sum_i |W_ji f_i| + |w_ref_j|)), the wrench's own scale. It only
#: matters for wrenches beyond load_tolerance / 1e-9 (1e6 N or N m by default), where rounding
#: alone exceeds an absolute tolerance.
RELATIVE_LOAD_TOLERANCE = 1e-9
#: The narrowest force range f_max - f_min the allocator accepts, relative to max(|f_min|,
#: |f_max|): the strict interior it returns (at least 1e-9 of the range from either bound)
#: must be representable in floating point, i.e. above the spacing of doubles near the bounds.
MIN_RELATIVE_FORCE_RANGE = 1e-6


def minimum_force_range(force_min, force_max) -> np.ndarray:
    """The narrowest allowed f_max - f_min (N) for these bounds (MIN_RELATIVE_FORCE_RANGE)."""
    return MIN_RELATIVE_FORCE_RANGE * np.maximum(np.abs(force_min), np.abs(force_max))


def _step_decrement_limit(tolerance: float) -> float:
    """Largest step decrement delta with (delta / (1 - delta))^2 <= tolerance."""
    root = math.sqrt(tolerance)
    return root / (1.0 + root)


class AllocationInputError(ValueError):
    """Invalid input to the allocator: wrong shape, non-finite value, n <= m, bad bounds or
    cost parameters. The message names the argument."""


@dataclass(slots=True)
class AllocationSolution:
    """Result of ForceAllocator.solve.

    forces: f, shape (n,), always inside [f_min, f_max] (strictly, by at least 1e-9 of the range).
    multipliers: lambda of the equality constraint (J-2 eq. (A1)), shape (m,).
    slack: s, shape (m,); zeros for the standard version.
    load_error: W f - w_ref, shape (m,) (-s at a converged slacked solution, ~0 standard).
    iterations: Newton steps taken.
    converged: the last step was a full Newton step whose decrement delta certifies the
        returned point: (delta / (1 - delta))^2 <= tolerance, and the point meets its
        constraint (W f + s = w_ref) within the tolerance of ``feasible`` (else "singular").
    feasible: every |load_error_j| <= max(load_tolerance, RELATIVE_LOAD_TOLERANCE x
        (sum_i |W_ji f_i| + |w_ref_j|)): the reference wrench is achieved, to the absolute
        tolerance or, for a wrench too large for that, relative to its scale.
    slack_active: slacked version and the reference is not achieved (feasible is False).
    status: "converged", "iteration_limit", "stalled" or "singular" (fallbacks: module docstring).
    newton_decrement: scaled Newton decrement of the last step computed.

    Treat the arrays as read-only: a solution passed back as warm_start is reused as is.
    """

    forces: np.ndarray
    multipliers: np.ndarray
    slack: np.ndarray
    load_error: np.ndarray
    iterations: int
    converged: bool
    feasible: bool
    slack_active: bool
    status: str
    newton_decrement: float
    _allocator: "ForceAllocator" = field(repr=False, compare=False)

    @property
    def cost(self) -> float:
        """g(f) of J-2 eq. (5) at the returned forces (the slack cost is not included)."""
        return self._allocator.cable_cost(self.forces)

    @property
    def slack_cost(self) -> float:
        """sum_j kappa_j (q s_j^2 + c (sqrt(eps + s_j^2) - sqrt(eps))); 0 without slack."""
        return self._allocator.slack_cost(self.slack)

    @property
    def load_error_norm(self) -> float:
        """max_j |W f - w_ref|_j."""
        return float(np.max(np.abs(self.load_error)))


def _as_parameter(value, name: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise AllocationInputError(
            f"{name} must be a number or a list of numbers, got {value!r}") from None
    if array.ndim > 1:
        raise AllocationInputError(
            f"{name} must be a scalar or a 1-D array, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise AllocationInputError(f"{name} must be finite, got {array.tolist()}")
    return array


class _CableParameters:
    """The cost parameters broadcast to n cables, derived constants and scratch buffers.

    ``evaluate`` computes gradient and Hessian diagonal of (5) with five elementwise ufuncs
    and one (2 x 7) @ (7 x n) product over the stacked rows
    [c1/gap_min, c2/gap_max, c1/gap_min^2, c2/gap_max^2, q f, -q f0, q] (q = 2/alpha^2),
    gap_min = f - f_min, gap_max = f_max - f.
    """

    __slots__ = ("count", "force_min", "force_max", "force_preferred", "quadratic", "barrier_min",
                 "barrier_max", "barrier_floor", "start", "start_min", "start_max", "reach_sign",
                 "interior_min", "interior_max",
                 "_bound_sign", "_bound_offset", "_barrier_weights", "_stack", "_stack_weights",
                 "_stack_curvature", "_stack_quadratic", "_combine")

    def __init__(self, allocator: "ForceAllocator", count: int):
        def spread(array: np.ndarray, name: str) -> np.ndarray:
            if array.ndim == 0:
                return np.full(count, float(array))
            if array.shape != (count,):
                raise AllocationInputError(
                    f"{name} has {array.shape[0]} entries but W has n = {count} columns")
            return array.copy()

        self.count = count
        self.force_min = spread(allocator._force_min, "f_min")
        self.force_max = spread(allocator._force_max, "f_max")
        self.force_preferred = spread(allocator._force_preferred, "f_pref")
        alpha = spread(allocator._alpha, "alpha")
        self.quadratic = 2.0 / alpha ** 2                     # d^2/df^2 of (f - f0)^2 / alpha^2
        self.barrier_min = spread(allocator._c1, "c1")
        self.barrier_max = spread(allocator._c2, "c2")
        self.barrier_floor = float(min(self.barrier_min.min(), self.barrier_max.min()))
        span = self.force_max - self.force_min
        margin = 1e-9 * span
        # At least one float step inside either bound, so that no returned force equals one
        # (the allocator refuses ranges too narrow for this to leave an interior).
        self.interior_min = np.maximum(self.force_min + margin,
                                       np.nextafter(self.force_min, np.inf))
        self.interior_max = np.minimum(self.force_max - margin,
                                       np.nextafter(self.force_max, -np.inf))
        # Cold start: f_pref pulled at least 1 % of the range inside the bounds.
        self.start_min = self.force_min + 0.01 * span
        self.start_max = self.force_max - 0.01 * span
        self.start = np.clip(self.force_preferred, self.start_min, self.start_max)
        self._bound_sign = np.array([[1.0], [-1.0]])
        # max(-df/gap_min, df/gap_max) = max(reach_sign df / gaps)
        self.reach_sign = -self._bound_sign
        self._bound_offset = np.vstack([-self.force_min, self.force_max])
        self._barrier_weights = np.vstack([self.barrier_min, self.barrier_max])
        self._stack = np.zeros((7, count))
        self._stack[5] = -self.quadratic * self.force_preferred
        self._stack[6] = self.quadratic
        self._stack_weights = self._stack[0:2]
        self._stack_curvature = self._stack[2:4]
        self._stack_quadratic = self._stack[4]
        self._combine = np.array([[-1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0],
                                  [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0]])

    def gaps(self, forces: np.ndarray) -> np.ndarray:
        """[f - f_min; f_max - f], shape (2, n)."""
        gaps = forces * self._bound_sign
        gaps += self._bound_offset
        return gaps

    def evaluate(self, forces: np.ndarray, gaps: np.ndarray):
        """(gradient, hessian diagonal) of (5) at forces with gaps = self.gaps(forces) > 0."""
        np.divide(self._barrier_weights, gaps, out=self._stack_weights)
        np.divide(self._stack_weights, gaps, out=self._stack_curvature)
        np.multiply(self.quadratic, forces, out=self._stack_quadratic)
        combined = np.dot(self._combine, self._stack)
        return combined[0], combined[1]


class _SlackedWorkspace:
    """The slacked problem in the augmented variables z = [f; s] (n + m entries):

        min g(f) + sigma(s)  s.t.  [W I] z = w_ref,

    sigma(s) = sum_j kappa_j (q s_j^2 + c (sqrt(eps + s_j^2) - sqrt(eps))). Its Hessian is
    diagonal, [h; h_s], so a Newton step on its KKT conditions (J-2 eq. (A1) with slack) is one
    Schur-complement solve of [W I] diag(1/[h; h_s]) [W I]^T = W H^-1 W^T + H_s^-1 (m x m,
    dposv), with the force and slack parts of every vector handled by the same calls.

    ``gaps`` are [f - f_min; f_max - f] of the force columns and 1 in the slack columns (shape
    (2, n + m)), so that the bound checks, the barrier terms and the fraction to boundary run
    over z as a whole (the slack columns have zero barrier weight and zero reach).

    ``evaluate`` computes gradient and Hessian diagonal with eight elementwise ufuncs and one
    (2 x 9) @ (9 x (n + m)) product over the stacked rows
    [c1/gap_min, c2/gap_max, c1/gap_min^2, c2/gap_max^2, Q z, -q f0, Q, kappa c/r^3,
    kappa c s/r] (q = 2/alpha^2, Q = [q; 2 kappa q], r = sqrt(eps + s^2); rows 7 and 8 are zero
    in the force columns, rows 0-3 and 5 in the slack columns); row 7 enters the Hessian with
    the factor eps.

    ``full_step_decrement_sq``: a step of Newton decrement^2 at most this is inside the fraction
    to boundary. Each gap's barrier c / gap^2 is part of h, so (df_i / gap_i)^2 <= df^T H df /
    min(c1, c2) <= decrement^2 / min(c1, c2): a scaled decrement <= 1/2 moves no force more than
    half its gap towards a bound (the fraction to boundary is 0.99).

    One instance per allocator, n and m; its buffers are scratch (one allocator per thread).
    """

    __slots__ = ("count", "augmented", "augmented_T", "root_smoothing", "full_step_decrement_sq",
                 "_force_columns", "_scaled", "_bound_sign", "_bound_offset", "_reach_sign",
                 "_barrier_weights", "_stack", "_stack_barrier", "_stack_barrier_curvature",
                 "_stack_quadratic", "_stack_slack_curvature", "_stack_slack_gradient",
                 "_combine", "_quadratic", "_linear", "_root", "_root_smoothing",
                 "_linear_over_root", "_force_preferred", "_half_quadratic", "_slack_quadratic",
                 "_smoothing")

    def __init__(self, allocator: "ForceAllocator", cables: _CableParameters, dof_count: int):
        count = cables.count
        size = count + dof_count
        kappa = allocator.slack_weights(dof_count)
        self.count = count
        self.augmented = np.zeros((dof_count, size))                   # [W I]
        self.augmented[:, count:] = np.eye(dof_count)
        self.augmented_T = self.augmented.T
        self._force_columns = self.augmented[:, :count]
        self._scaled = np.empty_like(self.augmented)
        # gaps = z * bound_sign + bound_offset: [f - f_min; f_max - f | 1, 1]
        self._bound_sign = np.zeros((2, size))
        self._bound_sign[:, :count] = cables._bound_sign
        self._bound_offset = np.ones((2, size))
        self._bound_offset[:, :count] = cables._bound_offset
        self._reach_sign = -self._bound_sign
        self._barrier_weights = np.zeros((2, size))
        self._barrier_weights[:, :count] = cables._barrier_weights
        self._smoothing = allocator.slack_smoothing
        self.root_smoothing = math.sqrt(self._smoothing)
        self._root_smoothing = np.full(dof_count, self.root_smoothing)
        self.full_step_decrement_sq = 0.25 * cables.barrier_floor
        self._slack_quadratic = allocator.slack_quadratic * kappa
        self._linear = allocator.slack_linear * kappa
        self._quadratic = np.concatenate((cables.quadratic, 2.0 * self._slack_quadratic))
        self._root = np.empty(dof_count)
        self._linear_over_root = np.empty(dof_count)
        self._stack = np.zeros((9, size))
        self._stack[5, :count] = -cables.quadratic * cables.force_preferred
        self._stack[6] = self._quadratic
        self._stack_barrier = self._stack[0:2]
        self._stack_barrier_curvature = self._stack[2:4]
        self._stack_quadratic = self._stack[4]
        self._stack_slack_curvature = self._stack[7, count:]
        self._stack_slack_gradient = self._stack[8, count:]
        self._combine = np.array([[-1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0],
                                  [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, self._smoothing, 0.0]])
        self._force_preferred = cables.force_preferred
        self._half_quadratic = 0.5 * cables.quadratic

    def load(self, W: np.ndarray) -> None:
        """[W I] for this solve's W (shape (m, n))."""
        self._force_columns[...] = W

    def gaps(self, point: np.ndarray) -> np.ndarray:
        """[f - f_min; f_max - f] of z = [f; s] in the force columns, 1 in the slack columns,
        shape (2, n + m)."""
        gaps = point * self._bound_sign
        gaps += self._bound_offset
        return gaps

    def step_to_boundary(self, step: np.ndarray, gaps: np.ndarray) -> float:
        """_step_to_boundary for a step dz = [df; ds] (the slack is unbounded)."""
        reach = float((step * self._reach_sign / gaps).max())
        return 1.0 if reach <= _FRACTION_TO_BOUNDARY else _FRACTION_TO_BOUNDARY / reach

    def evaluate(self, point: np.ndarray, gaps: np.ndarray):
        """(gradient, hessian diagonal) of g(f) + sigma(s), each shape (n + m,), at z = [f; s]
        with gaps = self.gaps(z) > 0."""
        np.divide(self._barrier_weights, gaps, self._stack_barrier)
        np.divide(self._stack_barrier, gaps, self._stack_barrier_curvature)
        np.multiply(self._quadratic, point, self._stack_quadratic)
        slack = point[self.count:]
        root = np.hypot(slack, self._root_smoothing, self._root)        # sqrt(eps + s^2)
        linear_over_root = np.divide(self._linear, root, self._linear_over_root)
        np.multiply(linear_over_root, slack, self._stack_slack_gradient)
        np.divide(linear_over_root, root, linear_over_root)
        np.divide(linear_over_root, root, self._stack_slack_curvature)
        combined = self._combine.dot(self._stack)
        return combined[0], combined[1]

    def objective(self, point: np.ndarray, gaps: np.ndarray) -> float:
        """g(f) + sigma(s) at z = [f; s] with gaps = self.gaps(z) > 0."""
        deviation = point[:self.count] - self._force_preferred
        slack = point[self.count:]
        return float(deviation.dot(self._half_quadratic * deviation)
                     - np.log(gaps).ravel().dot(self._barrier_weights.ravel())
                     + self._slack_quadratic.dot(slack * slack)
                     + self._linear.dot(np.sqrt(self._smoothing + slack * slack)
                                        - self.root_smoothing))

    def newton_step(self, gradient: np.ndarray, hessian: np.ndarray, primal):
        """(dz, mu = -lambda+, Newton decrement^2 dz^T [H; H_s] dz) of the KKT system
        [H; H_s] dz + [W I]^T lambda+ = -gradient, [W I] dz = -primal (None: 0), through
        ([W I] diag(1/[h; h_s]) [W I]^T) mu = [W I] diag(1/[h; h_s]) gradient - primal.
        Raises _SingularNewtonStep when the Schur complement is not positive definite or the
        step is not finite."""
        scaled = np.divide(self.augmented, hessian, self._scaled)
        rhs = scaled.dot(gradient)
        if primal is not None:
            rhs -= primal
        _, mu, info = dposv(scaled.dot(self.augmented_T), rhs)
        if info != 0:
            raise _SingularNewtonStep
        curvature_step = self.augmented_T.dot(mu)         # [H; H_s] dz = [W I]^T mu - gradient
        curvature_step -= gradient
        step = curvature_step / hessian
        decrement_sq = float(step.dot(curvature_step))
        # Every term h_i dz_i^2 is >= 0 or NaN: a finite sum means a finite step. Otherwise
        # the step may still be finite (the sum overflowed) and is then taken, as it comes.
        if not math.isfinite(decrement_sq) and not np.isfinite(step).all():
            raise _SingularNewtonStep
        return step, mu, decrement_sq


class ForceAllocator:
    """Force allocation by Newton's method on the KKT system of J-2 eq. (5) (module docstring).

    f_min, f_max, f_pref, alpha, c1, c2: scalars or length-n arrays (f_min < f_max, f_pref in
        [f_min, f_max], alpha, c1, c2 > 0). When all are scalars the allocator serves any n.
    slack_weights: None for the standard version; otherwise kappa, a scalar or one weight > 0
        per controlled DOF (length m), which selects the slacked version.
    slack_quadratic, slack_linear, slack_smoothing: q, c, eps of the slack cost.
    max_iterations: Newton step cap (fallback: see the module docstring).
    tolerance: bound on the scaled Newton decrement at the returned point (dimensionless;
        the default 1e-6 means force errors below ~5e-6 N with J-2's parameters).
    load_tolerance: max |W f - w_ref| (N, N m) for a solution to count as feasible.
    """

    def __init__(self, f_min, f_max, f_pref, alpha, c1, c2, *,
                 slack_weights=None, slack_quadratic: float = 1.0, slack_linear: float = 10.0,
                 slack_smoothing: float = 1e-6, max_iterations: int = 50,
                 tolerance: float = 1e-6, load_tolerance: float = 1e-3):
        self._force_min = _as_parameter(f_min, "f_min")
        self._force_max = _as_parameter(f_max, "f_max")
        self._force_preferred = _as_parameter(f_pref, "f_pref")
        self._alpha = _as_parameter(alpha, "alpha")
        self._c1 = _as_parameter(c1, "c1")
        self._c2 = _as_parameter(c2, "c2")
        lengths = {array.shape[0]
                   for array in (self._force_min, self._force_max, self._force_preferred,
                                 self._alpha, self._c1, self._c2)
                   if array.ndim == 1}
        if len(lengths) > 1:
            raise AllocationInputError(
                f"f_min, f_max, f_pref, alpha, c1, c2 must be scalars or arrays of one common "
                f"length n, got lengths {sorted(lengths)}")
        self._cable_count = lengths.pop() if lengths else None
        if np.any(self._force_min >= self._force_max):
            raise AllocationInputError(
                f"f_min must be < f_max, got f_min={self._force_min.tolist()}, "
                f"f_max={self._force_max.tolist()}")
        narrowest = minimum_force_range(self._force_min, self._force_max)
        if np.any(self._force_max - self._force_min < narrowest):
            raise AllocationInputError(
                f"f_max - f_min must be at least {MIN_RELATIVE_FORCE_RANGE:g} x max(|f_min|, "
                f"|f_max|) (here {np.max(narrowest):.3g} N) for a strict interior in floating "
                f"point, got f_min={self._force_min.tolist()}, f_max={self._force_max.tolist()}")
        if (np.any(self._force_preferred < self._force_min)
                or np.any(self._force_preferred > self._force_max)):
            raise AllocationInputError(
                f"f_pref must lie within [f_min, f_max], got {self._force_preferred.tolist()}")
        for name, array in (("alpha", self._alpha), ("c1", self._c1), ("c2", self._c2)):
            if np.any(array <= 0.0):
                raise AllocationInputError(f"{name} must be > 0, got {array.tolist()}")
        if slack_weights is None:
            self._slack_weights = None
        else:
            self._slack_weights = _as_parameter(slack_weights, "slack_weights")
            if np.any(self._slack_weights <= 0.0):
                raise AllocationInputError(
                    f"slack_weights must be > 0, got {self._slack_weights.tolist()}")
        for name, value in (("slack_quadratic", slack_quadratic), ("slack_linear", slack_linear),
                            ("slack_smoothing", slack_smoothing), ("tolerance", tolerance),
                            ("load_tolerance", load_tolerance)):
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value) or value <= 0):
                raise AllocationInputError(f"{name} must be a finite number > 0, got {value!r}")
        if (isinstance(max_iterations, bool) or not isinstance(max_iterations, int)
                or max_iterations < 1):
            raise AllocationInputError(
                f"max_iterations must be an integer >= 1, got {max_iterations!r}")
        self.slack_quadratic = float(slack_quadratic)
        self.slack_linear = float(slack_linear)
        self.slack_smoothing = float(slack_smoothing)
        self.max_iterations = max_iterations
        self.tolerance = float(tolerance)
        self.load_tolerance = float(load_tolerance)
        self._cables: dict[int, _CableParameters] = {}
        self._slack_cache: dict[int, np.ndarray] = {}
        self._slacked_workspaces: dict[tuple[int, int], _SlackedWorkspace] = {}
        if self._cable_count is not None:
            self._cables[self._cable_count] = _CableParameters(self, self._cable_count)

    # ------------------------------------------------------------------ properties / helpers
    @property
    def slacked(self) -> bool:
        """True for the slacked version (slack_weights given)."""
        return self._slack_weights is not None

    @property
    def cable_count(self) -> int | None:
        """n when any cost parameter is per cable, otherwise None (serves any n)."""
        return self._cable_count

    def cable_parameters(self, count: int) -> _CableParameters:
        """The cost parameters broadcast to ``count`` cables (attributes force_min, force_max,
        force_preferred, quadratic = 2/alpha^2, barrier_min = c1, barrier_max = c2, start)."""
        cables = self._cables.get(count)
        if cables is None:
            if self._cable_count is not None:
                raise AllocationInputError(
                    f"W has n = {count} columns but the allocator was configured for "
                    f"n = {self._cable_count} cables")
            cables = _CableParameters(self, count)
            self._cables[count] = cables
        return cables

    def slack_weights(self, dof_count: int) -> np.ndarray:
        """kappa broadcast to m controlled DOFs."""
        if self._slack_weights is None:
            raise AllocationInputError("this allocator is not slacked (slack_weights=None)")
        weights = self._slack_cache.get(dof_count)
        if weights is None:
            if self._slack_weights.ndim == 0:
                weights = np.full(dof_count, float(self._slack_weights))
            elif self._slack_weights.shape != (dof_count,):
                raise AllocationInputError(
                    f"slack_weights has {self._slack_weights.shape[0]} entries but W has "
                    f"m = {dof_count} rows")
            else:
                weights = self._slack_weights.copy()
            self._slack_cache[dof_count] = weights
        return weights

    def cable_cost(self, forces: np.ndarray) -> float:
        """g(f) of J-2 eq. (5); +inf outside the open bounds (and for a NaN force)."""
        forces = np.asarray(forces, dtype=float)
        cables = self.cable_parameters(forces.shape[0])
        below = forces - cables.force_min
        above = cables.force_max - forces
        if not ((below > 0.0).all() and (above > 0.0).all()):
            return math.inf
        deviation = forces - cables.force_preferred
        # Dot products, not a sum of an array of terms: the status of every solve carries
        # g(f), and these few elementwise calls cost a third of what they did.
        return float(0.5 * deviation.dot(cables.quadratic * deviation)
                     - cables.barrier_min.dot(np.log(below))
                     - cables.barrier_max.dot(np.log(above)))

    def cable_cost_gradient(self, forces: np.ndarray) -> np.ndarray:
        """grad g(f), shape (n,)."""
        forces = np.asarray(forces, dtype=float)
        cables = self.cable_parameters(forces.shape[0])
        return (cables.quadratic * (forces - cables.force_preferred)
                - cables.barrier_min / (forces - cables.force_min)
                + cables.barrier_max / (cables.force_max - forces))

    def cable_cost_hessian(self, forces: np.ndarray) -> np.ndarray:
        """The diagonal of the Hessian of g (it is diagonal), shape (n,)."""
        forces = np.asarray(forces, dtype=float)
        cables = self.cable_parameters(forces.shape[0])
        return (cables.quadratic + cables.barrier_min / (forces - cables.force_min) ** 2
                + cables.barrier_max / (cables.force_max - forces) ** 2)

    def slack_cost(self, slack: np.ndarray) -> float:
        """sum_j kappa_j (q s_j^2 + c (sqrt(eps + s_j^2) - sqrt(eps))); 0 for the standard
        version."""
        slack = np.asarray(slack, dtype=float)
        if self._slack_weights is None:
            return 0.0
        kappa = self.slack_weights(slack.shape[0])
        eps = self.slack_smoothing
        return float(np.sum(kappa * (self.slack_quadratic * slack ** 2
                                     + self.slack_linear * (np.sqrt(eps + slack ** 2)
                                                            - math.sqrt(eps)))))

    def slack_cost_gradient(self, slack: np.ndarray) -> np.ndarray:
        """Gradient of the slack cost, shape (m,)."""
        slack = np.asarray(slack, dtype=float)
        kappa = self.slack_weights(slack.shape[0])
        return kappa * (2.0 * self.slack_quadratic * slack
                        + self.slack_linear * slack / np.sqrt(self.slack_smoothing + slack ** 2))

    def slack_cost_hessian(self, slack: np.ndarray) -> np.ndarray:
        """The diagonal of the Hessian of the slack cost, shape (m,)."""
        slack = np.asarray(slack, dtype=float)
        kappa = self.slack_weights(slack.shape[0])
        eps = self.slack_smoothing
        return kappa * (2.0 * self.slack_quadratic
                        + self.slack_linear * eps / (eps + slack ** 2) ** 1.5)

    # ------------------------------------------------------------------ solve
    def solve(self, W: np.ndarray, w_ref: np.ndarray, warm_start=None) -> AllocationSolution:
        """f* = argmin g(f) s.t. W f = w_ref (slacked: W f + s = w_ref), see the module docstring.

        W: structure matrix, shape (m, n) with n > m (kinematics.structure_matrix).
        w_ref: reference wrench, shape (m,).
        warm_start: a previous AllocationSolution (forces, multipliers and slack are reused) or
            an array of n forces (pulled 1 % of the range inside the bounds); None starts cold
            from f_pref (likewise pulled inside).
        Raises AllocationInputError for non-finite or wrongly shaped input or n <= m.
        """
        if type(W) is not np.ndarray or W.dtype != np.float64:
            W = np.asarray(W, dtype=float)
        if W.ndim != 2:
            raise AllocationInputError(
                f"W must be a 2-D (m, n) structure matrix, got shape {W.shape}")
        dof_count, cable_count = W.shape
        if cable_count <= dof_count or dof_count < 1:
            raise AllocationInputError(
                f"W must have more cables than controlled DOFs (n > m >= 1), "
                f"got shape (m, n) = {W.shape}")
        if type(w_ref) is not np.ndarray or w_ref.dtype != np.float64:
            w_ref = np.asarray(w_ref, dtype=float)
        if w_ref.shape != (dof_count,):
            raise AllocationInputError(
                f"w_ref must have shape ({dof_count},) to match W, got {w_ref.shape}")
        # A sum of squares is finite iff every term is finite and not huge; only then is the
        # elementwise check needed, to tell non-finite input from huge (but finite) input.
        W_flat = W.ravel()
        magnitude = W_flat.dot(W_flat) + w_ref.dot(w_ref)
        huge = not magnitude < _HUGE_INPUT
        if huge:
            if not np.isfinite(W).all():
                raise AllocationInputError("W contains non-finite values")
            if not np.isfinite(w_ref).all():
                raise AllocationInputError(f"w_ref contains non-finite values: {w_ref.tolist()}")
        cables = self._cables.get(cable_count)
        if cables is None:
            cables = self.cable_parameters(cable_count)

        if warm_start is None:
            forces = cables.start
            multipliers = np.zeros(dof_count)
            slack = multipliers
        elif (type(warm_start) is AllocationSolution and warm_start._allocator is self
              and warm_start.status != STATUS_SINGULAR
              and warm_start.forces.shape == (cable_count,)
              and warm_start.multipliers.shape == (dof_count,)):
            # Our own solution: finite, strictly inside the bounds, arrays never mutated.
            forces, multipliers, slack = (warm_start.forces, warm_start.multipliers,
                                          warm_start.slack)
        else:
            forces, multipliers, slack = self._warm_start(warm_start, cables, dof_count)

        if huge:
            # Finite but absurd magnitudes overflow inside; the iterates stay bounded regardless
            # (non-finite steps end in the "singular" fallback), so silence the warnings.
            with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
                return self._dispatch(W, w_ref, cables, forces, multipliers, slack)
        return self._dispatch(W, w_ref, cables, forces, multipliers, slack)

    def _dispatch(self, W, w_ref, cables, forces, multipliers, slack) -> AllocationSolution:
        if self._slack_weights is None:
            return self._solve_standard(W, w_ref, cables, forces, multipliers)
        return self._solve_slacked(W, w_ref, cables, forces, multipliers, slack)

    def _warm_start(self, warm_start, cables: _CableParameters, dof_count: int):
        if isinstance(warm_start, AllocationSolution):
            forces = np.asarray(warm_start.forces, dtype=float)
            multipliers = np.asarray(warm_start.multipliers, dtype=float)
            slack = np.asarray(warm_start.slack, dtype=float)
            if (multipliers.shape != (dof_count,) or slack.shape != (dof_count,)
                    or not (np.isfinite(multipliers).all() and np.isfinite(slack).all())):
                multipliers = np.zeros(dof_count)
                slack = np.zeros(dof_count)
        else:
            forces = np.asarray(warm_start, dtype=float)
            multipliers = np.zeros(dof_count)
            slack = np.zeros(dof_count)
        if forces.shape != (cables.count,):
            raise AllocationInputError(
                f"warm_start has forces of shape {forces.shape}, expected ({cables.count},)")
        if not np.isfinite(forces).all():
            raise AllocationInputError("warm_start forces contain non-finite values")
        # A foreign guess is pulled 1 % of the range inside the bounds (as the cold start): a
        # point hugging a bound has huge barrier gradients and the Newton steps crawl.
        forces = np.minimum(np.maximum(forces, cables.start_min), cables.start_max)
        return forces, multipliers.copy(), slack.copy()

    def _within_tolerance(self, error, W, w_ref, forces) -> bool:
        """Every |error_j| within max(load_tolerance, RELATIVE_LOAD_TOLERANCE x (sum_i
        |W_ji f_i| + |w_ref_j|)), the wrench's scale; False if not finite."""
        tolerance = self.load_tolerance
        if error.dot(error) <= tolerance * tolerance:        # |e|_max <= |e|_2: cheap, sufficient
            return True
        # Scaled before summing, so that the scale of a huge (finite) wrench cannot overflow.
        allowed = np.dot(np.abs(W) * RELATIVE_LOAD_TOLERANCE, np.abs(forces))
        allowed += RELATIVE_LOAD_TOLERANCE * np.abs(w_ref)
        np.maximum(allowed, self.load_tolerance, out=allowed)
        return bool(np.all(np.abs(error) <= allowed))

    def _finish(self, W, w_ref, cables: _CableParameters, forces, multipliers, slack, iterations,
                status, decrement_sq, slacked: bool) -> AllocationSolution:
        # Every accepted iterate is strictly inside; the clamp only absorbs rounding.
        forces = np.minimum(np.maximum(forces, cables.interior_min), cables.interior_max)
        load_error = W.dot(forces)
        load_error -= w_ref
        feasible = self._within_tolerance(load_error, W, w_ref, forces)
        # A converged step satisfies its constraint (W f + s = w_ref) to rounding; if it does
        # not, the Schur solve lost its accuracy (W H^-1 W^T numerically singular): no claim.
        if status == STATUS_CONVERGED and not (
                self._within_tolerance(load_error + slack, W, w_ref, forces) if slacked
                else feasible):
            status = STATUS_SINGULAR
        converged = status == STATUS_CONVERGED
        return AllocationSolution(
            forces, multipliers, slack, load_error, iterations, converged, feasible,
            slacked and not feasible, status,
            math.sqrt(max(decrement_sq, 0.0) / cables.barrier_floor), self)

    def _solve_standard(self, W, w_ref, cables: _CableParameters, forces, multipliers):
        """Newton on grad g + W^T lambda = 0, W f = w_ref with a diagonal-Hessian Schur step."""
        W_T = W.T
        evaluate = cables.evaluate
        barrier_floor = cables.barrier_floor
        fast_sq = _FAST_DECREMENT * _FAST_DECREMENT * barrier_floor
        tolerance_sq = _step_decrement_limit(self.tolerance) ** 2 * barrier_floor

        primal = np.dot(W, forces)
        primal -= w_ref
        primal_zero = False         # W f = w_ref holds (after a full step)
        gaps = cables.gaps(forces)
        gradient, hessian = evaluate(forces, gaps)
        mu = -multipliers           # mu = -lambda, the sign the Schur solve yields
        residual_sq = -1.0          # KKT residual norm^2 at the current point, when known
        decrement_sq = math.inf
        iterations = 0
        status = STATUS_ITERATION_LIMIT

        def lower_residual(t, trial, trial_gaps):
            """The trial's KKT state if its residual norm decreases enough (Armijo), else None."""
            trial_multipliers = multipliers + t * multiplier_step
            trial_primal = primal * (1.0 - t)          # W (f + t df) - w_ref, exactly
            trial_gradient, trial_hessian = evaluate(trial, trial_gaps)
            trial_dual = trial_gradient + np.dot(W_T, trial_multipliers)
            trial_residual_sq = float(trial_dual.dot(trial_dual) + trial_primal.dot(trial_primal))
            if trial_residual_sq > (1.0 - _ARMIJO * t) ** 2 * residual_sq:
                return None
            return (trial_multipliers, trial_primal, trial_gradient, trial_hessian,
                    trial_residual_sq)

        while iterations < self.max_iterations:
            # h df + W^T lambda+ = -gradient, W df = -primal, h diagonal; with mu = -lambda+:
            # (W H^-1 W^T) mu = W H^-1 gradient - primal, df = H^-1 (W^T mu - gradient).
            scaled = W / hessian
            rhs = np.dot(scaled, gradient)
            if not primal_zero:
                rhs -= primal
            _, new_mu, info = dposv(np.dot(scaled, W_T), rhs)
            if info != 0:
                status = STATUS_SINGULAR
                break
            step = np.dot(W_T, new_mu)
            step -= gradient
            step /= hessian
            decrement_sq = float(step.dot(hessian * step))
            if decrement_sq <= fast_sq:
                # Full step inside the Dikin ellipsoid: strictly feasible, quadratic convergence.
                iterations += 1
                forces = forces + step
                mu = new_mu
                if decrement_sq <= tolerance_sq:
                    status = STATUS_CONVERGED
                    break
                primal_zero = True
                gaps = cables.gaps(forces)
                gradient, hessian = evaluate(forces, gaps)
                residual_sq = -1.0
                continue
            if not math.isfinite(decrement_sq):
                status = STATUS_SINGULAR
                break
            # Damped step: fraction to boundary, then backtracking on the KKT residual norm.
            if primal_zero:
                primal = np.zeros(W.shape[0])
                primal_zero = False
            multipliers = -mu
            if residual_sq < 0.0:
                dual = gradient + np.dot(W_T, multipliers)
                residual_sq = float(dual.dot(dual) + primal.dot(primal))
            multiplier_step = -new_mu - multipliers
            found = _backtrack(forces, step, cables.gaps,
                               _step_to_boundary(step, gaps, cables), lower_residual)
            if found is None:
                status = STATUS_STALLED
                break
            iterations += 1
            _, forces, gaps, (trial_multipliers, primal, gradient, hessian, residual_sq) = found
            mu = -trial_multipliers
        return self._finish(W, w_ref, cables, forces, -mu, np.zeros(W.shape[0]), iterations,
                            status, decrement_sq, False)

    def _solve_slacked(self, W, w_ref, cables: _CableParameters, forces, multipliers, slack):
        """Newton on min g(f) + sigma(s) s.t. W f + s = w_ref, in two phases.

        1. Infeasible start from (f, s, lambda) of the warm start (cold: f_pref, 0, 0): the
           primal-dual Newton step linearises W f + s = w_ref about the previous solution, which
           splits a change of w_ref between forces and slack as the converged solution would;
           fraction-to-boundary and backtracking on the KKT residual norm. This converges in a
           few steps along a trajectory.
        2. If phase 1 has not converged after a few steps (typically a new, infeasible w_ref:
           the forces pile up at the bounds and the multipliers grow slowly), restart on the
           constraint, s = w_ref - W f, and continue with feasible-start Newton steps
           (W df + ds = 0) backtracked on the objective (Armijo), which always decreases.
        The slack cost is not self-concordant, so every step is line-searched, except a last
        one whose decrement already meets the convergence test: it is taken as is (phase 1:
        if it stays within the fraction to boundary, which the decrement guarantees, see
        _SlackedWorkspace) without evaluating the point it reaches, which is returned.

        Both phases work on z = [f; s] with [W I] z = w_ref (_SlackedWorkspace): the KKT
        conditions (J-2 eq. (A1) with slack) grad g(f) + W^T lambda = 0, grad sigma(s) + lambda
        = 0, W f + s = w_ref are those of one diagonal-Hessian problem in z, solved as the
        standard version solves its own.
        """
        dof_count = W.shape[0]
        count = cables.count
        workspace = self._slacked_workspace(cables, dof_count)
        workspace.load(W)
        augmented = workspace.augmented
        augmented_T = workspace.augmented_T
        evaluate = workspace.evaluate
        newton_step = workspace.newton_step
        gaps_of = workspace.gaps
        tolerance_sq = _step_decrement_limit(self.tolerance) ** 2 * cables.barrier_floor
        full_step_sq = workspace.full_step_decrement_sq
        max_iterations = self.max_iterations
        decrement_sq = math.inf
        iterations = 0
        status = STATUS_ITERATION_LIMIT

        point = np.concatenate((forces, slack))              # z = [f; s]
        mu = -multipliers                                     # mu = -lambda (Schur solve's sign)
        gaps = gaps_of(point)

        def lower_residual(t, trial, trial_gaps):
            """The trial's KKT state if its residual norm decreases enough (Armijo), else None."""
            trial_mu = newton_mu if t == 1.0 else mu + t * (newton_mu - mu)
            trial_gradient, trial_hessian = evaluate(trial, trial_gaps)
            trial_dual = augmented_T.dot(trial_mu)          # [W I]^T lambda = -[W I]^T mu
            np.subtract(trial_gradient, trial_dual, trial_dual)
            trial_residual_sq = float(trial_dual.dot(trial_dual))
            if t == 1.0 or primal is None:
                trial_primal = None                         # [W I] (z + dz) = w_ref, exactly
            else:
                trial_primal = primal * (1.0 - t)
                trial_residual_sq += float(trial_primal.dot(trial_primal))
            if trial_residual_sq > (1.0 - _ARMIJO * t) ** 2 * residual_sq:
                return None
            return trial_mu, trial_primal, trial_gradient, trial_hessian, trial_residual_sq

        def lower_objective(t, trial, trial_gaps):
            """The trial's objective if it decreases enough (Armijo), else None."""
            trial_value = workspace.objective(trial, trial_gaps)
            if trial_value > value - _ARMIJO * t * decrement_sq:
                return None
            return trial_value

        try:
            # Phase 1: infeasible start, backtracking on the KKT residual.
            gradient, hessian = evaluate(point, gaps)
            primal = augmented.dot(point)                   # W f + s - w_ref; None once zero
            primal -= w_ref
            dual = augmented_T.dot(mu)
            np.subtract(gradient, dual, dual)
            residual_sq = float(dual.dot(dual) + primal.dot(primal))
            phase_one_limit = min(max_iterations, _SLACK_PHASE_ONE_ITERATIONS)
            while iterations < phase_one_limit:
                # newton_mu: mu+ of the full Newton step (mu of an accepted step of length t
                # lies a fraction t of the way there).
                step, newton_mu, decrement_sq = newton_step(gradient, hessian, primal)
                t = (1.0 if decrement_sq <= full_step_sq
                     else workspace.step_to_boundary(step, gaps))
                if t == 1.0 and decrement_sq <= tolerance_sq:
                    # Converged: the full step, within the fraction to boundary, is the answer.
                    iterations += 1
                    point = point + step
                    mu = newton_mu
                    status = STATUS_CONVERGED
                    break
                found = _backtrack(point, step, gaps_of, t, lower_residual)
                if found is None:
                    break
                iterations += 1
                _, point, gaps, (mu, primal, gradient, hessian, residual_sq) = found

            if status == STATUS_ITERATION_LIMIT:
                # Phase 2: on the constraint, Armijo backtracking on the objective. A slack far
                # outside the sharp region |s| ~ sqrt(eps) of the square-root term would be thrown
                # across s = 0 by the Newton step (the model is poor there) and zig-zag; such a
                # crossing is cut to land on s = 0, where the model is accurate (a breakpoint rule,
                # as for l1 terms).
                forces = point[:count]
                point = np.concatenate((forces, w_ref - W.dot(forces)))
                gradient, hessian = evaluate(point, gaps)
                value = workspace.objective(point, gaps)
                sharp = _SLACK_SHARP_WIDTHS * workspace.root_smoothing
                while iterations < max_iterations:
                    step, mu, decrement_sq = newton_step(gradient, hessian, None)
                    # Below the objective's rounding the line search cannot judge a step any more;
                    # the full Newton step is then as good as it gets, if it stays within the
                    # fraction to boundary (else it is line-searched as any other).
                    t = (1.0 if decrement_sq <= full_step_sq
                         else workspace.step_to_boundary(step, gaps))
                    if t == 1.0 and (decrement_sq <= tolerance_sq
                                     or decrement_sq <= 1e-13 * (1.0 + abs(value))):
                        iterations += 1
                        point = point + step
                        status = STATUS_CONVERGED
                        break
                    slack, slack_step = point[count:], step[count:]
                    crossing = (np.abs(slack) > sharp) & (slack * (slack + t * slack_step) < 0.0)
                    if crossing.any():
                        t = float(np.min(-slack[crossing] / slack_step[crossing]))
                    found = _backtrack(point, step, gaps_of, t, lower_objective)
                    if found is None:
                        # At the rounding floor of the objective a small decrement is convergence.
                        small = decrement_sq <= _SLACK_STALL_DECREMENT ** 2 * cables.barrier_floor
                        status = STATUS_CONVERGED if small else STATUS_STALLED
                        break
                    iterations += 1
                    _, point, gaps, value = found
                    gradient, hessian = evaluate(point, gaps)
        except _SingularNewtonStep:
            status = STATUS_SINGULAR
        return self._finish(W, w_ref, cables, point[:count], -mu, point[count:], iterations,
                            status, decrement_sq, True)

    def _slacked_workspace(self, cables: _CableParameters, dof_count: int) -> "_SlackedWorkspace":
        """The slacked solve's constants and scratch buffers for n cables and m DOFs."""
        key = (cables.count, dof_count)
        workspace = self._slacked_workspaces.get(key)
        if workspace is None:
            workspace = _SlackedWorkspace(self, cables, dof_count)
            self._slacked_workspaces[key] = workspace
        return workspace


class _SingularNewtonStep(Exception):
    """The Schur complement of a Newton step is not positive definite (or the step is not
    finite): the solve ends with STATUS_SINGULAR."""


def _step_to_boundary(step: np.ndarray, gaps: np.ndarray, cables: _CableParameters) -> float:
    """The longest step fraction t <= 1 along ``step`` that goes at most
    _FRACTION_TO_BOUNDARY of the way to the nearest force bound (fraction to boundary)."""
    reach = float(np.max(step * cables.reach_sign / gaps))
    return 1.0 if reach <= _FRACTION_TO_BOUNDARY else _FRACTION_TO_BOUNDARY / reach


def _backtrack(start: np.ndarray, step: np.ndarray, gaps_of: Callable[[np.ndarray], np.ndarray],
               t: float, accept: Callable[[float, np.ndarray, np.ndarray], Any]):
    """Backtracking line search: from the fraction ``t``, halve it until the trial point
    start + t step has all gaps ``gaps_of(trial)`` > 0 (forces strictly inside their bounds)
    and ``accept(t, trial, trial_gaps)`` returns the trial's state (not None). Returns
    (t, trial, trial_gaps, state), or None once t is below _MIN_STEP (the step is stalled)."""
    while t >= _MIN_STEP:
        trial = start + step if t == 1.0 else start + t * step
        trial_gaps = gaps_of(trial)
        if trial_gaps.min() > 0.0:
            state = accept(t, trial, trial_gaps)
            if state is not None:
                return t, trial, trial_gaps, state
        t *= _BACKTRACK
    return None


def kkt_residual(allocator: ForceAllocator, W: np.ndarray, w_ref: np.ndarray,
                 solution: AllocationSolution) -> tuple[float, float]:
    """(max |grad g + W^T lambda|, max |W f + s - w_ref|) at a solution: the stationarity and
    primal parts of J-2 eq. (A1) (slacked: also grad sigma(s) + lambda in the first)."""
    W = np.asarray(W, dtype=float)
    dual = allocator.cable_cost_gradient(solution.forces) + W.T @ solution.multipliers
    stationarity = float(np.max(np.abs(dual)))
    if allocator.slacked:
        slack_dual = allocator.slack_cost_gradient(solution.slack) + solution.multipliers
        stationarity = max(stationarity, float(np.max(np.abs(slack_dual))))
    primal = W @ solution.forces + solution.slack - np.asarray(w_ref, dtype=float)
    return stationarity, float(np.max(np.abs(primal)))
