"""Wrench feasibility (J-2 section 2.3): Definition 1, Proposition 1 and the wrench-feasible
workspace N over a discretised N_req.

A wrench v is feasible at a pose when some f with f_min <= f <= f_max gives W(eta) f = v, i.e.
v lies in the zonotope W_fe(eta) (Definition 1). By Proposition 1 the box W_req(eta) of eq. (6)
lies in W_fe(eta) iff its 2^m vertices do (W_fe is convex). Each vertex is scored by its
*feasibility margin*

    margin(v) = max_{f, t} t   s.t.  W f = v,  f_min + t <= f <= f_max - t,

the largest distance (N) by which every cable force can stay inside its bounds while producing
v: margin >= 0 iff v is feasible, a negative margin is how far the bounds would have to widen.
With n = m + 1 cables (the J-2 case) the solutions of W f = v form a line f = f_p + s f_null and
the margin is the maximum of a concave piecewise-linear function of s, found exactly at the
crossings of its rising and falling pieces (vectorised over poses and vertices); otherwise, or
when W is rank deficient, the linear programme above is solved with scipy.optimize.linprog
(HiGHS). A wrench outside the range of a rank-deficient W has margin -inf.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from reathm_allocation.kinematics import structure_matrix
from reathm_allocation.placement.spec import PlacementProblem, full_pose

__all__ = [
    "box_vertices",
    "sign_pattern",
    "lp_vertex_margin",
    "vertex_margins",
    "VertexCheck",
    "PoseFeasibility",
    "pose_feasibility",
    "structure_matrices",
    "requirement_vertices",
    "workspace_margins",
    "FeasibilityMap",
    "feasibility_map",
]

_RANK_TOLERANCE = 1e-10
_NULL_TOLERANCE = 1e-12
_CHUNK = 256


def box_vertices(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 2^m vertices of the box lower <= w <= upper (J-2 eq. (6)) and their sign patterns
    (-1 at the lower, +1 at the upper bound), each (2^m, m), in the order of itertools.product
    over (-1, +1)."""
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=lower.shape[0])))
    vertices = np.where(signs > 0.0, upper, lower)
    return vertices, signs


def sign_pattern(signs) -> str:
    """A vertex named by its sign pattern, e.g. '(+,-,+)'."""
    return "(" + ",".join("+" if sign > 0 else "-" for sign in signs) + ")"


def lp_vertex_margin(W: np.ndarray, vertex: np.ndarray, force_min: np.ndarray,
                     force_max: np.ndarray) -> float:
    """margin(v) of the module docstring by linear programming (HiGHS); -inf when W f = v has
    no solution at all."""
    W = np.asarray(W, dtype=float)
    dof_count, cable_count = W.shape
    force_min = np.broadcast_to(np.asarray(force_min, dtype=float), (cable_count,))
    force_max = np.broadcast_to(np.asarray(force_max, dtype=float), (cable_count,))
    # Variables (f, t); maximise t.
    objective = np.zeros(cable_count + 1)
    objective[-1] = -1.0
    identity = np.eye(cable_count)
    ones = np.ones((cable_count, 1))
    inequality = np.vstack([np.hstack([-identity, ones]), np.hstack([identity, ones])])
    bounds_rhs = np.concatenate([-force_min, force_max])
    equality = np.hstack([W, np.zeros((dof_count, 1))])
    result = linprog(objective, A_ub=inequality, b_ub=bounds_rhs, A_eq=equality,
                     b_eq=np.asarray(vertex, dtype=float),
                     bounds=[(None, None)] * (cable_count + 1), method="highs")
    if result.status == 2:
        return -math.inf
    if result.status != 0:
        raise RuntimeError(f"linprog failed on a wrench feasibility problem: {result.message}")
    return float(-result.fun)


def _line_margins(particular: np.ndarray, null: np.ndarray, force_min: np.ndarray,
                  force_max: np.ndarray) -> np.ndarray:
    """max_s min_i min(f_p,i + s n_i - f_min,i, f_max,i - f_p,i - s n_i) for f_p (P, V, n),
    n (P, n)."""
    offsets = np.concatenate([particular - force_min,
                              force_max - particular], axis=2)                   # (P, V, 2n)
    slopes = np.concatenate([null, -null], axis=1)                               # (P, 2n)
    rising = slopes > _NULL_TOLERANCE
    falling = slopes < -_NULL_TOLERANCE
    pair_valid = rising[:, :, None] & falling[:, None, :]                        # (P, 2n, 2n)
    slope_gap = slopes[:, :, None] - slopes[:, None, :]
    safe_gap = np.where(pair_valid, slope_gap, 1.0)
    # s where rising line j meets falling line k.
    crossings = ((offsets[:, :, None, :] - offsets[:, :, :, None])
                 / safe_gap[:, None, :, :])                                      # (P, V, 2n, 2n)
    count = slopes.shape[1]
    crossings = crossings.reshape(crossings.shape[0], crossings.shape[1], count * count)
    values = np.min(offsets[:, :, None, :] + slopes[:, None, None, :] * crossings[..., None],
                    axis=3)
    values = np.where(pair_valid.reshape(pair_valid.shape[0], 1, count * count), values, -np.inf)
    return values.max(axis=2)


def vertex_margins(W: np.ndarray, vertices: np.ndarray, force_min, force_max) -> np.ndarray:
    """margin(v) (module docstring) for every vertex at every pose.

    W: (m, n) or (P, m, n); vertices: (V, m) or (P, V, m). Returns (V,) or (P, V)."""
    W = np.asarray(W, dtype=float)
    vertices = np.asarray(vertices, dtype=float)
    single = W.ndim == 2
    if single:
        W = W[None]
    if vertices.ndim == 2:
        vertices = np.broadcast_to(vertices, (W.shape[0],) + vertices.shape)
    pose_count, dof_count, cable_count = W.shape
    if vertices.shape[0] != pose_count or vertices.shape[2] != dof_count:
        raise ValueError(f"vertices of shape {vertices.shape} do not match W of shape {W.shape}")
    force_min = np.broadcast_to(np.asarray(force_min, dtype=float), (cable_count,))
    force_max = np.broadcast_to(np.asarray(force_max, dtype=float), (cable_count,))
    margins = np.empty(vertices.shape[:2])
    for start in range(0, pose_count, _CHUNK):
        stop = min(start + _CHUNK, pose_count)
        block = W[start:stop]
        left, singular, right = np.linalg.svd(block, full_matrices=True)
        full_rank = singular[:, -1] > _RANK_TOLERANCE * np.maximum(singular[:, 0], 1e-300)
        fast = full_rank if cable_count == dof_count + 1 else np.zeros(stop - start, dtype=bool)
        if np.any(fast):
            rows = np.flatnonzero(fast)
            projected = (np.einsum("pji,pvj->pvi", left[rows], vertices[start:stop][rows])
                         / singular[rows, None, :])
            particular = np.einsum("pin,pvi->pvn", right[rows, :dof_count, :], projected)
            margins[start + rows] = _line_margins(particular, right[rows, -1, :], force_min,
                                                  force_max)
        for row in np.flatnonzero(~fast):
            margins[start + row] = [lp_vertex_margin(block[row], vertex, force_min, force_max)
                                    for vertex in vertices[start + row]]
    return margins[0] if single else margins


@dataclass(frozen=True)
class VertexCheck:
    """One vertex of W_req at a pose: its sign pattern, wrench and feasibility margin (N)."""

    signs: str
    wrench: np.ndarray
    margin: float

    @property
    def feasible(self) -> bool:
        return self.margin >= 0.0


@dataclass(frozen=True)
class PoseFeasibility:
    """Proposition 1 at one pose: feasible iff every vertex of W_req(eta) is in W_fe(eta)."""

    pose: np.ndarray
    vertices: tuple[VertexCheck, ...]

    @property
    def margin(self) -> float:
        """The smallest vertex margin (N)."""
        return min(vertex.margin for vertex in self.vertices)

    @property
    def feasible(self) -> bool:
        return all(vertex.feasible for vertex in self.vertices)

    @property
    def failing(self) -> tuple[VertexCheck, ...]:
        return tuple(vertex for vertex in self.vertices if not vertex.feasible)


def pose_feasibility(W: np.ndarray, lower: np.ndarray, upper: np.ndarray, force_min, force_max,
                     pose: np.ndarray | None = None) -> PoseFeasibility:
    """Proposition 1 for the box lower <= w <= upper at a pose with structure matrix W."""
    vertices, signs = box_vertices(lower, upper)
    margins = vertex_margins(W, vertices, force_min, force_max)
    return PoseFeasibility(
        np.asarray(pose if pose is not None else [], dtype=float),
        tuple(VertexCheck(sign_pattern(sign), vertex, float(margin))
              for sign, vertex, margin in zip(signs, vertices, margins)))


def structure_matrices(problem: PlacementProblem, exit_points: np.ndarray,
                       poses: np.ndarray) -> np.ndarray:
    """W(eta) (J-2 eq. (3)) of the controlled DOFs at each (x, y, yaw) pose, (P, m, n).
    Raises reathm_allocation.kinematics.KinematicsError (a ValueError) at a zero-length cable."""
    dofs = problem.dof_indices
    return np.array(
        [structure_matrix(full_pose(pose), exit_points, problem.anchors, dofs) for pose in poses]
    ).reshape(len(poses), problem.dof_count, problem.cable_count)


def requirement_vertices(problem: PlacementProblem,
                         poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices of W_req(eta) at each pose, (P, 2^m, m), and their sign patterns (2^m, m)."""
    _, signs = box_vertices(problem.wrench.lower, problem.wrench.upper)
    shifts = np.asarray(poses, dtype=float) @ problem.wrench.pose_gain.T                  # (P, m)
    base = np.where(signs > 0.0, problem.wrench.upper, problem.wrench.lower)              # (V, m)
    return base[None, :, :] + shifts[:, None, :], signs


def workspace_margins(problem: PlacementProblem, poses: np.ndarray,
                      matrices: np.ndarray) -> np.ndarray:
    """The feasibility margin of each pose (the smallest over the vertices of W_req), (P,):
    the pose is wrench feasible (in N) iff its margin is >= 0."""
    vertices, _ = requirement_vertices(problem, poses)
    margins = vertex_margins(matrices, vertices, problem.cost.force_min, problem.cost.force_max)
    return margins.min(axis=1)


@dataclass(frozen=True)
class FeasibilityMap:
    """J-2 Fig. 11: for each (x, y) the largest yaw bound psi such that every sampled pose
    (x, y, yaw) with |yaw| <= psi is wrench feasible (-1 where (x, y, 0) already is not)."""

    xs: np.ndarray
    ys: np.ndarray
    yaw_extent: np.ndarray      # (len(xs), len(ys)), rad; -1 where infeasible at yaw 0


def feasibility_map(problem: PlacementProblem, exit_points: np.ndarray, x_range, y_range,
                    spacing: float, yaw_step: float, yaw_max: float) -> FeasibilityMap:
    """The map of J-2 Fig. 11 over a rectangle. Yaw is scanned outwards from 0 in steps of
    yaw_step up to yaw_max (both signs) and stops at the first infeasible pose of a column."""
    xs = np.arange(x_range[0] + spacing / 2, x_range[1], spacing)
    ys = np.arange(y_range[0] + spacing / 2, y_range[1], spacing)
    grid_x, grid_y = np.meshgrid(xs, ys, indexing="ij")
    points = np.column_stack([grid_x.ravel(), grid_y.ravel()])
    extent = np.full(points.shape[0], -1.0)
    active = np.ones(points.shape[0], dtype=bool)
    levels = np.arange(0.0, yaw_max + 1e-12, yaw_step)
    for level in levels:
        rows = np.flatnonzero(active)
        if rows.size == 0:
            break
        yaws = [0.0] if level == 0.0 else [level, -level]
        ok = np.ones(rows.size, dtype=bool)
        for yaw in yaws:
            poses = np.column_stack([points[rows], np.full(rows.size, yaw)])
            try:
                matrices = structure_matrices(problem, exit_points, poses)
            except ValueError:
                matrices = None
            if matrices is None:    # a zero-length cable somewhere: check pose by pose
                margins = np.array([_margin_or_fail(problem, exit_points, pose) for pose in poses])
            else:
                margins = workspace_margins(problem, poses, matrices)
            ok &= margins >= 0.0
        extent[rows[ok]] = level
        active[rows[~ok]] = False
    return FeasibilityMap(xs, ys, extent.reshape(grid_x.shape))


def _margin_or_fail(problem: PlacementProblem, exit_points: np.ndarray, pose: np.ndarray) -> float:
    try:
        matrices = structure_matrices(problem, exit_points, pose[None])
    except ValueError:
        return -math.inf
    return float(workspace_margins(problem, pose[None], matrices)[0])
