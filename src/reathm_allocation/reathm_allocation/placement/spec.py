"""The actuator placement problem of J-2 Procedure 1, step 1 (problem specification), read from
a ROS 2 parameter YAML file and validated.

The problem is planar: the platform moves in eta_3 = (x, y, yaw) (J-2 section 4.1.1) and the
controlled DOFs are x, y and optionally yaw. Poses in this package are (x, y, yaw) triples;
the full pose handed to the kinematics is (x, y, 0, 0, 0, yaw).

File layout (``/**: ros__parameters: placement_problem: ...``; every key below is under
``placement_problem.``; see config/placement/j2_barge.yaml for the J-2 section 4 case)::

    name: j2_barge
    controlled_dofs: [x, "y", yaw]        # m DOFs of w (quote "y": rcl reads y as a boolean)
    cables: [cable_1, cable_2, cable_3, cable_4]    # n actuators
    cable_1: {anchor: [0.175, 0.95, 0.0]}           # r_i^b (J-2 Table 2 (a)), m
    cost:                                 # g(f) of J-2 eq. (5) and the bounds f_min, f_max
      force_min: 1.0                      # N (one number, or one per cable)
      force_max: 50.0
      preferred_force: 10.0               # f_0
      alpha: 20.0
      c1: 0.1
      c2: 0.1
    workspace:                            # N_req, J-2 eq. (14)
      centre: [0.0, 0.0]                  # (x0, y0), m
      quadratic: [1.0, 2.0]               # rho = (q_x (x-x0)^2 + q_y (y-y0)^2) / bound
      bound: 3.0                          # N_req,xy: rho < 1
      yaw_lower_deg: [-20.0, 10.0]        # psi_min(rho) = a + b rho (degrees)
      yaw_upper_deg: [20.0, -10.0]        # psi_max(rho) = a + b rho
      grid: {spacing: 0.2, yaw_spacing_deg: 4.0, boundary_points: 48}
    wrench_requirement:                   # W_req(eta), J-2 eqs. (6), (15)
      lower: [-12.0, -8.0, -2.0]          # w_min(eta) = lower + G (x, y, yaw)
      upper: [12.0, 8.0, 2.0]             # w_max(eta) = upper + G (x, y, yaw)
      pose_gain: [-2.0, 0.0, 0.0,  0.0, -1.0, 0.0,  0.0, 0.0, -1.0]   # G, m x 3, row-major
    placement:                            # J-2 eqs. (9)-(13)
      walls: [lambda_1, lambda_2, lambda_3]          # basin walls, in the order of l_pa
      lambda_1: {start: [0.0, 3.35], end: [8.1, 3.35]}
      protrusion: 0.1                     # m the exit point stands off the wall (4.1.2)
      exit_height: 0.0                    # z of the exit points without crossing offset
      mirror_x: [1.0, 1.0, -1.0, -1.0]    # p_ai = (mirror_x_i x_act, mirror_y_i y_act, ...)
      mirror_y: [1.0, -1.0, -1.0, 1.0]
      crossing: {axis: "y", z_offset: 0.025, z_sign: [-1.0, 1.0, -1.0, 1.0]}
    collision:                            # J-2 Algorithm 1
      critical_distance: 0.005            # delta_lim, m
      hull_x: [...]                       # convex platform hull polygon in {b}, m
      hull_y: [...]
      hull_z: 0.0
    prioritisations: [prioritisation_1]   # performance weights of J-2 eq. (8), one set each
    prioritisation_1: {kappa_g: 10.0, kappa_1: [5.0, 5.0, 2.5], kappa_2: [...], kappa_3: [...]}
    search: {parameter_step: 0.1, refine_step: 0.01, refine_window: 1,
             allocation_tolerance: 1.0e-6}
    references: [actuator_configuration_1]          # optional fixed configurations to assess
    actuator_configuration_1: {exit_x: [...], exit_y: [...], exit_z: [...]}
    reference_poses: [platform_configuration_1]     # optional poses for Proposition 1 reports
    platform_configuration_1: {configuration: actuator_configuration_1, pose: [0.0, 0.0, 0.0]}
    plots: {enabled: true, map_spacing: 0.2, map_yaw_step_deg: 2.0, map_yaw_max_deg: 30.0}

Placement parameterisation (J-2 eqs. (9)-(13)). The walls are the basin walls themselves; each
is moved towards the basin origin by the protrusion (the actuator stands 10 cm off the wall,
J-2 4.1.2) and consecutive walls that share an end point are joined at the intersection of
their moved lines. For the J-2 basin (16.2 m x 6.7 m, walls at x = 8.1, y = +-3.35) this gives
exactly Lambda_1..3 of eq. (11) (y = 3.25, x = 8, y = -3.25). The placement parameter l_pa is
the arc length along these exit lines in the order given, so eq. (13) holds: l_pa = x_act on
Lambda_1, 8 + (3.25 - y_act) = 11.25 - y_act on Lambda_2, 22.5 - x_act on Lambda_3. The point
at l_pa is (x_act, y_act), the exit point of the first cable; the others follow by the mirror
signs (eq. 9). The class is *crossed* when the first cable's exit point and its anchor lie on
opposite sides of the crossing axis (J-2: y_act <= 0, i.e. l_pa >= 11.25); then the exit
points are raised or lowered by z_sign_i * z_offset (eq. 12), otherwise they stay at
exit_height.

Every problem raises :class:`PlacementSpecError` (a reathm_common.params.ParameterError, so a
ValueError) naming the dotted key.

Size limits, so that a resolution set too fine fails at once instead of exhausting the memory
or running for hours (the J-2 case needs K = 1,231 cells, 1,705 check poses and 226 coarse
placements, about two minutes on one core):

* the (x, y) grid of ``workspace.grid.spacing`` at most ``MAX_XY_CELLS`` = 100,000 cells and
  K (with ``yaw_spacing_deg``) at most ``MAX_CELLS`` = 100,000; ``boundary_points`` at most
  ``MAX_BOUNDARY_POINTS`` = 10,000;
* at most ``MAX_PLACEMENTS`` = 10,000 coarse placements (total wall length /
  ``search.parameter_step``) and as many fine ones per class optimum (2 ``refine_window`` + 1
  coarse steps / ``search.refine_step``);
* the search's pose evaluations (check poses x placements, coarse and fine for each class of
  each prioritisation) at most ``MAX_POSE_EVALUATIONS`` = 5,000,000;
* each wrench-feasible workspace map (``plots.map_spacing`` over the basin,
  ``map_yaw_step_deg`` up to ``map_yaw_max_deg`` <= 180) at most ``MAX_MAP_POSES`` =
  2,000,000 poses;
* ``search.allocation_tolerance`` at most 1e-3 (as ``allocation.tolerance``).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from reathm_common.params import (
    ParameterError,
    get_bool,
    get_choice,
    get_float,
    get_float_array,
    get_float_per_item,
    get_int,
    get_positive_float,
    get_str,
    get_str_array,
    load_parameter_file,
)

__all__ = [
    "PlacementSpecError",
    "PLANAR_DOFS",
    "CableCost",
    "WorkspaceRequirement",
    "WrenchRequirement",
    "PerformanceWeights",
    "WallPlacement",
    "PlatformHull",
    "SearchSettings",
    "PlotSettings",
    "ReferenceConfiguration",
    "ReferencePose",
    "PlacementProblem",
    "problem_from_params",
    "load_problem",
    "full_pose",
]

ROOT = "placement_problem"

MAX_XY_CELLS = 100_000
MAX_CELLS = 100_000
MAX_BOUNDARY_POINTS = 10_000
MAX_PLACEMENTS = 10_000
MAX_POSE_EVALUATIONS = 5_000_000
MAX_MAP_POSES = 2_000_000
MAX_ALLOCATION_TOLERANCE = 1e-3

#: The planar pose coordinates (x, y, yaw) and their indices in the 6-DOF pose eta.
PLANAR_DOFS = ("x", "y", "yaw")
_POSE_INDEX = {"x": 0, "y": 1, "yaw": 5}

_GEOMETRY_TOLERANCE = 1e-9


class PlacementSpecError(ParameterError):
    """A placement problem specification is missing a value, has a wrong type, is out of range
    or is geometrically impossible. ``key`` is the dotted parameter name."""


def full_pose(pose: np.ndarray) -> np.ndarray:
    """(x, y, yaw) -> eta = (x, y, 0, 0, 0, yaw)."""
    return np.array([pose[0], pose[1], 0.0, 0.0, 0.0, pose[2]], dtype=float)


def _key(name: str) -> str:
    return f"{ROOT}.{name}"


def _wrap(function, params, name, *args, **kwargs):
    """Call a reathm_common getter and re-raise its ParameterError as PlacementSpecError."""
    try:
        return function(params, _key(name), *args, **kwargs)
    except PlacementSpecError:
        raise
    except ParameterError as error:
        raise PlacementSpecError(error.key, error.problem) from None


def _per_cable(params, name: str, count: int, *, positive: bool = False) -> np.ndarray:
    """One number for every cable, or one per cable (reathm_common.params.get_float_per_item)."""
    return np.array(_wrap(get_float_per_item, params, name, count, positive=positive))


def _non_negative_array(params, name: str, length: int) -> np.ndarray:
    values = np.array(_wrap(get_float_array, params, name, length=length))
    if np.any(values < 0.0):
        raise PlacementSpecError(_key(name), f"weights must be >= 0, got {values.tolist()}")
    return values


def _signs(params, name: str, length: int) -> np.ndarray:
    values = np.array(_wrap(get_float_array, params, name, length=length))
    if not np.all(np.isin(values, (-1.0, 1.0))):
        raise PlacementSpecError(_key(name), f"must hold only 1.0 and -1.0, got {values.tolist()}")
    return values


# --------------------------------------------------------------------------- parts


@dataclass(frozen=True)
class CableCost:
    """The cable cost g(f) of J-2 eq. (5) and the tension bounds f_min, f_max, shape (n,) each."""

    force_min: np.ndarray
    force_max: np.ndarray
    preferred_force: np.ndarray
    alpha: np.ndarray
    c1: np.ndarray
    c2: np.ndarray

    def allocator(self, tolerance: float = 1e-6):
        """The force allocator (reathm_allocation.allocation.ForceAllocator) for this cost."""
        from reathm_allocation.allocation import ForceAllocator

        return ForceAllocator(self.force_min, self.force_max, self.preferred_force, self.alpha,
                              self.c1, self.c2, tolerance=tolerance)


@dataclass(frozen=True)
class WorkspaceRequirement:
    """N_req of J-2 eq. (14), generalised: an ellipse in (x, y) and yaw limits linear in the
    normalised radius rho = (q_x (x - x0)^2 + q_y (y - y0)^2) / bound,

        rho < 1,   yaw_lower[0] + yaw_lower[1] rho <= yaw <= yaw_upper[0] + yaw_upper[1] rho,

    discretised into K equal cells (J-2 eq. (7)): cell centres on the grid x0 + i dx,
    y0 + j dx, k dyaw (integers i, j, k) that satisfy N_req."""

    centre: np.ndarray
    quadratic: np.ndarray
    bound: float
    yaw_lower: np.ndarray          # rad, (value at rho = 0, change per unit rho)
    yaw_upper: np.ndarray          # rad
    spacing: float                 # m
    yaw_spacing: float             # rad
    boundary_points: int

    def normalised_radius(self, x, y) -> np.ndarray:
        dx = np.asarray(x, dtype=float) - self.centre[0]
        dy = np.asarray(y, dtype=float) - self.centre[1]
        return (self.quadratic[0] * dx ** 2 + self.quadratic[1] * dy ** 2) / self.bound

    def yaw_limits(self, rho) -> tuple[np.ndarray, np.ndarray]:
        """(psi_min, psi_max) in rad at normalised radius rho."""
        rho = np.asarray(rho, dtype=float)
        return (self.yaw_lower[0] + self.yaw_lower[1] * rho,
                self.yaw_upper[0] + self.yaw_upper[1] * rho)

    def contains(self, poses: np.ndarray) -> np.ndarray:
        """Whether each (x, y, yaw) pose lies in N_req (boolean array)."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        rho = self.normalised_radius(poses[:, 0], poses[:, 1])
        low, high = self.yaw_limits(rho)
        return (rho < 1.0) & (poses[:, 2] >= low - 1e-12) & (poses[:, 2] <= high + 1e-12)

    def semi_axes(self) -> np.ndarray:
        return np.sqrt(self.bound / self.quadratic)

    def xy_cells(self) -> np.ndarray:
        """Centres (J, 2) of the (x, y) cells inside N_req,xy."""
        half = self.semi_axes()
        counts = np.floor(half / self.spacing).astype(int)
        xs = self.centre[0] + self.spacing * np.arange(-counts[0], counts[0] + 1)
        ys = self.centre[1] + self.spacing * np.arange(-counts[1], counts[1] + 1)
        grid_x, grid_y = np.meshgrid(xs, ys, indexing="ij")
        inside = self.normalised_radius(grid_x, grid_y) < 1.0
        return np.column_stack([grid_x[inside], grid_y[inside]])

    def cells(self) -> np.ndarray:
        """The K cell centres (x, y, yaw) of the discretised N_req, ordered along a serpentine
        path (neighbouring cells follow each other, for warm starts)."""
        cells = []
        xy = self.xy_cells()
        if xy.size == 0:
            return np.zeros((0, 3))
        xs = np.unique(xy[:, 0])
        column_flip = False
        for x_index, x in enumerate(xs):
            column = xy[np.isclose(xy[:, 0], x)]
            column = column[np.argsort(column[:, 1])]
            if x_index % 2:
                column = column[::-1]
            for x_value, y_value in column:
                low, high = self.yaw_limits(self.normalised_radius(x_value, y_value))
                first = math.ceil(low / self.yaw_spacing - 1e-9)
                last = math.floor(high / self.yaw_spacing + 1e-9)
                yaws = self.yaw_spacing * np.arange(first, last + 1)
                if column_flip:
                    yaws = yaws[::-1]
                column_flip = not column_flip
                cells.extend((x_value, y_value, yaw) for yaw in yaws)
        return np.array(cells, dtype=float).reshape(-1, 3)

    def boundary_poses(self) -> np.ndarray:
        """Extra poses checked for wrench feasibility and collisions beyond the cell centres:
        every (x, y) cell centre at its two yaw limits, and the perimeter of N_req,xy (points
        at rho = 1 - 1e-9, where N_req is open) at its yaw limits and at yaw 0."""
        xy = self.xy_cells()
        low, high = self.yaw_limits(self.normalised_radius(xy[:, 0], xy[:, 1]))
        extremes = np.vstack([np.column_stack([xy, low]), np.column_stack([xy, high])])
        angles = np.linspace(0.0, 2.0 * np.pi, self.boundary_points, endpoint=False)
        scale = self.semi_axes() * math.sqrt(1.0 - 1e-9)
        px = self.centre[0] + scale[0] * np.cos(angles)
        py = self.centre[1] + scale[1] * np.sin(angles)
        edge_low, edge_high = self.yaw_limits(self.normalised_radius(px, py))
        rims = [np.column_stack([px, py, edge_low]), np.column_stack([px, py, edge_high])]
        if np.all(edge_low <= 0.0) and np.all(edge_high >= 0.0):
            rims.append(np.column_stack([px, py, np.zeros_like(px)]))
        return np.vstack([extremes] + rims)

    def check_poses(self) -> np.ndarray:
        """All poses at which N_req subset of N and collision freedom are checked."""
        return np.vstack([self.cells(), self.boundary_poses()])


@dataclass(frozen=True)
class WrenchRequirement:
    """W_req(eta) of J-2 eq. (6) with the affine pose dependence of eq. (15):
    w_min(eta) = lower + G eta_3, w_max(eta) = upper + G eta_3, eta_3 = (x, y, yaw)."""

    lower: np.ndarray            # (m,)
    upper: np.ndarray            # (m,)
    pose_gain: np.ndarray        # G, (m, 3)

    def box(self, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(w_min, w_max) at the (x, y, yaw) pose."""
        shift = self.pose_gain @ np.asarray(pose, dtype=float)
        return self.lower + shift, self.upper + shift


@dataclass(frozen=True)
class PerformanceWeights:
    """kappa_g, kappa_1, kappa_2, kappa_3 of J-2 eq. (8), all >= 0 (kappa_1..3 of shape (m,))."""

    name: str
    kappa_g: float
    kappa_1: np.ndarray
    kappa_2: np.ndarray
    kappa_3: np.ndarray

    def __post_init__(self) -> None:
        if not math.isfinite(self.kappa_g) or self.kappa_g < 0.0:
            raise ValueError(
                f"weights '{self.name}': kappa_g must be finite and >= 0, got {self.kappa_g}")
        for label in ("kappa_1", "kappa_2", "kappa_3"):
            values = np.asarray(getattr(self, label), dtype=float)
            if values.ndim != 1 or not np.all(np.isfinite(values)) or np.any(values < 0.0):
                raise ValueError(f"weights '{self.name}': {label} must be finite and >= 0, "
                                 f"got {values.tolist()}")
            object.__setattr__(self, label, values)
        if not (self.kappa_1.shape == self.kappa_2.shape == self.kappa_3.shape):
            raise ValueError(
                f"weights '{self.name}': kappa_1, kappa_2, kappa_3 must have one length m")

    def stacked(self) -> np.ndarray:
        """[kappa_g, kappa_1, kappa_2, kappa_3] as one vector of length 1 + 3m, the weights of
        the stacked per-pose terms (performance.PoseCostTerms.stacked)."""
        return np.concatenate([[self.kappa_g], self.kappa_1, self.kappa_2, self.kappa_3])


@dataclass(frozen=True)
class WallPlacement:
    """The placement constraints of J-2 eqs. (9)-(13) (module docstring).

    walls: the basin wall segments (k, 2, 2) as given; exit_lines: the lines the first exit
    point may lie on, (k, 2, 2), the walls moved inwards by the protrusion and joined.
    """

    wall_names: tuple[str, ...]
    walls: np.ndarray
    protrusion: float
    exit_lines: np.ndarray
    mirror_x: np.ndarray
    mirror_y: np.ndarray
    exit_height: float
    crossing_axis: int             # 0 = x, 1 = y
    crossing_z_offset: float
    crossing_z_sign: np.ndarray
    lead_anchor: np.ndarray        # r_1^b, decides the crossing class

    @property
    def cumulative_lengths(self) -> np.ndarray:
        lengths = np.linalg.norm(self.exit_lines[:, 1] - self.exit_lines[:, 0], axis=1)
        return np.concatenate([[0.0], np.cumsum(lengths)])

    @property
    def total_length(self) -> float:
        """The range of l_pa: [0, total_length] (22.5 m for J-2)."""
        return float(self.cumulative_lengths[-1])

    def segment_index(self, parameter: float) -> int:
        """The exit line holding l_pa (at a joint the later one; both give the same point)."""
        self._check_parameter(parameter)
        index = int(np.searchsorted(self.cumulative_lengths, parameter, side="right")) - 1
        return min(max(index, 0), len(self.exit_lines) - 1)

    def _check_parameter(self, parameter: float) -> None:
        if (not math.isfinite(parameter) or parameter < -1e-12
                or parameter > self.total_length + 1e-12):
            raise ValueError(
                f"placement parameter l_pa = {parameter} outside [0, {self.total_length:.6g}] "
                f"(the length of the exit lines along {list(self.wall_names)})")

    def lead_exit(self, parameter: float) -> np.ndarray:
        """(x_act, y_act) at l_pa (J-2 eq. (13) inverted)."""
        index = self.segment_index(parameter)
        start, end = self.exit_lines[index]
        length = float(np.linalg.norm(end - start))
        along = min(max(parameter - self.cumulative_lengths[index], 0.0), length)
        return start + (end - start) * (along / length)

    def parameter_of(self, point: np.ndarray) -> float:
        """l_pa of the point on the exit lines nearest to ``point`` (x_act, y_act)."""
        point = np.asarray(point, dtype=float)
        best = (math.inf, 0.0)
        for index, (start, end) in enumerate(self.exit_lines):
            direction = end - start
            length = float(np.linalg.norm(direction))
            along = float(np.clip(np.dot(point - start, direction) / length, 0.0, length))
            distance = float(np.linalg.norm(start + direction * along / length - point))
            if distance < best[0] - 1e-12:
                best = (distance, self.cumulative_lengths[index] + along)
        return best[1]

    def is_crossed(self, parameter: float) -> bool:
        """Crossed class (J-2 eq. (12)): the first exit point and its anchor on opposite sides of
        the crossing axis (J-2: y_act <= 0)."""
        lead = self.lead_exit(parameter)
        return bool(lead[self.crossing_axis] * self.lead_anchor[self.crossing_axis] <= 0.0)

    def exit_points(self, parameter: float) -> np.ndarray:
        """p_a1..p_an of J-2 eq. (9) at l_pa, shape (n, 3)."""
        lead = self.lead_exit(parameter)
        z_offset = self.crossing_z_offset if self.is_crossed(parameter) else 0.0
        return np.column_stack([self.mirror_x * lead[0], self.mirror_y * lead[1],
                                self.exit_height + self.crossing_z_sign * z_offset])


@dataclass(frozen=True)
class PlatformHull:
    """A convex polygon enclosing the platform in {b} (J-2 2.4), counterclockwise, at height z,
    and for each cable the hull edges its anchor lies on (the cable starts there: those edges
    are not distance-checked; instead the cable must leave the hull outwards)."""

    vertices: np.ndarray                      # (k, 3) in {b}
    anchor_edges: tuple[tuple[int, ...], ...]  # per cable, indices of the edges through its anchor
    critical_distance: float                  # delta_lim of Algorithm 1

    @property
    def edge_count(self) -> int:
        return self.vertices.shape[0]

    def inward_normals(self) -> np.ndarray:
        """Unit inward normals of the edges in the hull plane, (k, 2) (counterclockwise order)."""
        edges = np.roll(self.vertices[:, :2], -1, axis=0) - self.vertices[:, :2]
        normals = np.column_stack([-edges[:, 1], edges[:, 0]])
        return normals / np.linalg.norm(normals, axis=1)[:, None]


@dataclass(frozen=True)
class SearchSettings:
    """The search of J-2 Procedure 1 step 2 over l_pa: a coarse grid of ``parameter_step`` over
    [0, total_length], then a fine grid of ``refine_step`` over +-refine_window coarse steps
    around each class optimum of each prioritisation."""

    parameter_step: float
    refine_step: float
    refine_window: int
    allocation_tolerance: float


@dataclass(frozen=True)
class PlotSettings:
    """Resolution of the wrench-feasible workspace map (J-2 Fig. 11)."""

    enabled: bool
    map_spacing: float
    map_yaw_step: float        # rad
    map_yaw_max: float         # rad


@dataclass(frozen=True)
class ReferenceConfiguration:
    """A fixed actuator configuration to assess (J-2 Table 2 (d), (e))."""

    name: str
    exit_points: np.ndarray    # (n, 3)


@dataclass(frozen=True)
class ReferencePose:
    """A platform configuration (J-2 Table 2 (c)): a reference configuration at a pose."""

    name: str
    configuration: str
    pose: np.ndarray           # (x, y, yaw)


@dataclass(frozen=True)
class PlacementProblem:
    """J-2 Procedure 1, step 1: everything the search needs."""

    name: str
    controlled_dofs: tuple[str, ...]
    cable_names: tuple[str, ...]
    anchors: np.ndarray
    cost: CableCost
    workspace: WorkspaceRequirement
    wrench: WrenchRequirement
    placement: WallPlacement
    hull: PlatformHull
    prioritisations: tuple[PerformanceWeights, ...]
    search: SearchSettings
    references: tuple[ReferenceConfiguration, ...]
    reference_poses: tuple[ReferencePose, ...]
    plots: PlotSettings

    @property
    def cable_count(self) -> int:
        return self.anchors.shape[0]

    @property
    def dof_count(self) -> int:
        return len(self.controlled_dofs)

    @property
    def dof_indices(self) -> list[int]:
        """Indices of the controlled DOFs in the 6-DOF pose / wrench (x 0, y 1, yaw 5)."""
        return [_POSE_INDEX[name] for name in self.controlled_dofs]

    def reference(self, name: str) -> ReferenceConfiguration:
        for configuration in self.references:
            if configuration.name == name:
                return configuration
        raise KeyError(name)


# --------------------------------------------------------------------------- readers


def _read_cost(params, count: int) -> CableCost:
    force_min = _per_cable(params, "cost.force_min", count)
    force_max = _per_cable(params, "cost.force_max", count)
    if np.any(force_min >= force_max):
        raise PlacementSpecError(_key("cost.force_max"),
                                 f"must exceed cost.force_min, got f_min={force_min.tolist()}, "
                                 f"f_max={force_max.tolist()}")
    preferred = _per_cable(params, "cost.preferred_force", count)
    if np.any(preferred <= force_min) or np.any(preferred >= force_max):
        raise PlacementSpecError(_key("cost.preferred_force"),
                                 f"must lie strictly between cost.force_min and cost.force_max, "
                                 f"got {preferred.tolist()}")
    values = {}
    for name in ("alpha", "c1", "c2"):
        values[name] = _per_cable(params, f"cost.{name}", count, positive=True)
    return CableCost(force_min, force_max, preferred, values["alpha"], values["c1"], values["c2"])


def _read_workspace(params) -> WorkspaceRequirement:
    centre = np.array(_wrap(get_float_array, params, "workspace.centre", [0.0, 0.0], length=2))
    quadratic = np.array(_wrap(get_float_array, params, "workspace.quadratic", length=2))
    if np.any(quadratic <= 0.0):
        raise PlacementSpecError(_key("workspace.quadratic"),
                                 f"both coefficients must be > 0 (an ellipse), "
                                 f"got {quadratic.tolist()}")
    bound = _wrap(get_float, params, "workspace.bound")
    if bound <= 0.0:
        raise PlacementSpecError(_key("workspace.bound"),
                                 f"must be > 0, got {bound}: "
                                 f"the workspace requirement N_req would be empty")
    yaw_lower = np.radians(_wrap(get_float_array, params, "workspace.yaw_lower_deg", length=2))
    yaw_upper = np.radians(_wrap(get_float_array, params, "workspace.yaw_upper_deg", length=2))
    # The yaw range is linear in rho on [0, 1): it is empty everywhere iff it is empty at both
    # ends.
    width = [yaw_upper[0] - yaw_lower[0],
             (yaw_upper[0] + yaw_upper[1]) - (yaw_lower[0] + yaw_lower[1])]
    if max(width) < 0.0:
        raise PlacementSpecError(_key("workspace.yaw_upper_deg"),
                                 "the yaw range psi_min(rho) <= psi <= psi_max(rho) is empty "
                                 "for every rho in [0, 1): "
                                 "the workspace requirement N_req is empty")
    spacing = _wrap(get_positive_float, params, "workspace.grid.spacing")
    yaw_spacing = math.radians(_wrap(get_positive_float, params, "workspace.grid.yaw_spacing_deg"))
    boundary = _wrap(get_int, params, "workspace.grid.boundary_points", 48, minimum=0,
                     maximum=MAX_BOUNDARY_POINTS)
    half = np.sqrt(bound / quadratic)
    xy_count = float(np.prod(2.0 * np.floor(half / spacing) + 1.0))
    if xy_count > MAX_XY_CELLS:
        raise PlacementSpecError(
            _key("workspace.grid.spacing"),
            f"{spacing:g} m gives {xy_count:.3g} (x, y) cells over the semi-axes "
            f"{np.round(half, 4).tolist()} m, more than {MAX_XY_CELLS:,}")
    workspace = WorkspaceRequirement(centre, quadratic, bound, yaw_lower, yaw_upper, spacing,
                                     yaw_spacing, boundary)
    xy = workspace.xy_cells()
    low, high = workspace.yaw_limits(workspace.normalised_radius(xy[:, 0], xy[:, 1]))
    yaw_counts = (np.floor(high / yaw_spacing + 1e-9) - np.ceil(low / yaw_spacing - 1e-9) + 1.0)
    cell_count = float(np.clip(yaw_counts, 0.0, None).sum())
    if cell_count > MAX_CELLS:
        raise PlacementSpecError(
            _key("workspace.grid.yaw_spacing_deg"),
            f"{math.degrees(yaw_spacing):g} deg with spacing {spacing:g} m gives "
            f"K = {cell_count:.3g} cells, more than {MAX_CELLS:,}")
    if workspace.cells().shape[0] == 0:
        raise PlacementSpecError(
            _key("workspace.grid"),
            f"the discretised workspace requirement N_req holds no cell (semi-axes "
            f"{np.round(workspace.semi_axes(), 4).tolist()} m, spacing {spacing} m, yaw spacing "
            f"{math.degrees(yaw_spacing):g} deg): N_req is empty or degenerate at this resolution")
    return workspace


def _read_wrench(params, dof_count: int) -> WrenchRequirement:
    lower = np.array(_wrap(get_float_array, params, "wrench_requirement.lower", length=dof_count))
    upper = np.array(_wrap(get_float_array, params, "wrench_requirement.upper", length=dof_count))
    if np.any(lower > upper):
        raise PlacementSpecError(_key("wrench_requirement.upper"),
                                 f"must be >= wrench_requirement.lower, "
                                 f"got lower={lower.tolist()}, upper={upper.tolist()}")
    gain = np.array(_wrap(get_float_array, params, "wrench_requirement.pose_gain",
                          [0.0] * (3 * dof_count), length=3 * dof_count)).reshape(dof_count, 3)
    return WrenchRequirement(lower, upper, gain)


def _offset_walls(names, walls: np.ndarray, protrusion: float) -> np.ndarray:
    """Move each wall towards the origin by the protrusion; join walls sharing an end point."""
    count = walls.shape[0]
    normals = np.zeros((count, 2))
    for index, (start, end) in enumerate(walls):
        direction = end - start
        length = float(np.linalg.norm(direction))
        key = _key(f"placement.{names[index]}")
        if length <= _GEOMETRY_TOLERANCE:
            raise PlacementSpecError(key,
                                     "start and end coincide: a wall must have a positive length")
        normal = np.array([-direction[1], direction[0]]) / length
        side = float(np.dot(normal, -start))
        if abs(side) <= _GEOMETRY_TOLERANCE:
            raise PlacementSpecError(key, "the wall line passes through the basin origin: "
                                          "its inner side is undefined")
        normals[index] = normal if side > 0.0 else -normal
    offsets = walls + protrusion * normals[:, None, :]

    def joined(first: int, second: int) -> np.ndarray | None:
        """Intersection of the moved lines of two walls meeting at a corner."""
        if np.linalg.norm(walls[first, 1] - walls[second, 0]) > 1e-9:
            return None
        d1 = walls[first, 1] - walls[first, 0]
        d2 = walls[second, 1] - walls[second, 0]
        matrix = np.column_stack([d1, -d2])
        if abs(np.linalg.det(matrix)) <= 1e-12 * np.linalg.norm(d1) * np.linalg.norm(d2):
            return offsets[first, 1]       # collinear walls: the moved end point is shared
        along = np.linalg.solve(matrix, offsets[second, 0] - offsets[first, 0])
        return offsets[first, 0] + along[0] * d1

    lines = offsets.copy()
    for index in range(count - 1):
        corner = joined(index, index + 1)
        if corner is not None:
            lines[index, 1] = corner
            lines[index + 1, 0] = corner
    for index in range(count):
        if (np.dot(lines[index, 1] - lines[index, 0], walls[index, 1] - walls[index, 0])
                <= _GEOMETRY_TOLERANCE):
            raise PlacementSpecError(_key("placement.protrusion"),
                                     f"a protrusion of {protrusion} m leaves no room on wall "
                                     f"'{names[index]}'")
    return lines


def _read_placement(params, anchors: np.ndarray) -> WallPlacement:
    count = anchors.shape[0]
    names = _wrap(get_str_array, params, "placement.walls", min_length=1)
    walls = np.zeros((len(names), 2, 2))
    for index, name in enumerate(names):
        walls[index, 0] = _wrap(get_float_array, params, f"placement.{name}.start", length=2)
        walls[index, 1] = _wrap(get_float_array, params, f"placement.{name}.end", length=2)
    protrusion = _wrap(get_float, params, "placement.protrusion", 0.0, minimum=0.0)
    lines = _offset_walls(names, walls, protrusion)
    mirror_x = _signs(params, "placement.mirror_x", count)
    mirror_y = _signs(params, "placement.mirror_y", count)
    if mirror_x[0] != 1.0 or mirror_y[0] != 1.0:
        raise PlacementSpecError(_key("placement.mirror_x"),
                                 "the first cable carries the placement (x_act, y_act): "
                                 "its mirror signs must be 1.0")
    axis = {"x": 0, "y": 1}[_wrap(get_choice, params, "placement.crossing.axis", ["x", "y"], "y")]
    z_offset = _wrap(get_float, params, "placement.crossing.z_offset", 0.0, minimum=0.0)
    z_sign = (_signs(params, "placement.crossing.z_sign", count)
              if _key("placement.crossing.z_sign") in params else np.ones(count))
    if anchors[0, axis] == 0.0:
        raise PlacementSpecError(_key("placement.crossing.axis"),
                                 "the first cable's anchor lies on the crossing axis: "
                                 "the crossing class is undefined")
    return WallPlacement(tuple(names), walls, protrusion, lines, mirror_x, mirror_y,
                         _wrap(get_float, params, "placement.exit_height", 0.0),
                         axis, z_offset, z_sign, anchors[0].copy())


def _read_hull(params, anchors: np.ndarray) -> PlatformHull:
    xs = _wrap(get_float_array, params, "collision.hull_x", min_length=3)
    ys = _wrap(get_float_array, params, "collision.hull_y", length=len(xs))
    z = _wrap(get_float, params, "collision.hull_z", 0.0)
    critical = _wrap(get_positive_float, params, "collision.critical_distance")
    polygon = np.column_stack([xs, ys])
    edges = np.roll(polygon, -1, axis=0) - polygon
    if np.any(np.linalg.norm(edges, axis=1) <= _GEOMETRY_TOLERANCE):
        raise PlacementSpecError(_key("collision.hull_x"), "the hull has repeated vertices")
    turns = (edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
             - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0])
    if np.all(turns < 0.0):
        polygon = polygon[::-1]
    elif not np.all(turns > 0.0):
        raise PlacementSpecError(_key("collision.hull_x"),
                                 "the hull polygon (collision.hull_x, collision.hull_y) "
                                 "must be strictly convex")
    vertices = np.column_stack([polygon, np.full(len(polygon), z)])
    edges = np.roll(polygon, -1, axis=0) - polygon
    anchor_edges = []
    for cable, anchor in enumerate(anchors):
        touching = []
        for index, (start, edge) in enumerate(zip(polygon, edges)):
            along = float(np.dot(anchor[:2] - start, edge) / np.dot(edge, edge))
            gap = np.linalg.norm(start + np.clip(along, 0.0, 1.0) * edge - anchor[:2])
            if gap <= 1e-6:
                touching.append(index)
        if not touching:
            raise PlacementSpecError(
                _key("collision.hull_x"),
                f"anchor {cable + 1} at {anchor[:2].tolist()} is not on the hull boundary: "
                f"the hull is the convex "
                f"outline the cables leave from, each anchor must lie on it (a vertex or an edge)")
        anchor_edges.append(tuple(touching))
    return PlatformHull(vertices, tuple(anchor_edges), critical)


def _read_weights(params, name: str, dof_count: int) -> PerformanceWeights:
    kappa_g = _wrap(get_float, params, f"{name}.kappa_g")
    if kappa_g < 0.0:
        raise PlacementSpecError(_key(f"{name}.kappa_g"), f"weights must be >= 0, got {kappa_g}")
    return PerformanceWeights(name, kappa_g,
                              *(_non_negative_array(params, f"{name}.kappa_{index}", dof_count)
                                for index in (1, 2, 3)))


def _read_search(params) -> SearchSettings:
    step = _wrap(get_positive_float, params, "search.parameter_step")
    refine = _wrap(get_positive_float, params, "search.refine_step", step)
    if refine > step:
        raise PlacementSpecError(_key("search.refine_step"),
                                 f"must be <= search.parameter_step = {step}")
    tolerance = _wrap(get_positive_float, params, "search.allocation_tolerance", 1e-6)
    if tolerance > MAX_ALLOCATION_TOLERANCE:
        raise PlacementSpecError(_key("search.allocation_tolerance"),
                                 f"must be <= {MAX_ALLOCATION_TOLERANCE:g}, got {tolerance:g}")
    return SearchSettings(step, refine,
                          _wrap(get_int, params, "search.refine_window", 1, minimum=0),
                          tolerance)


def _placement_count(key: str, span: float, step: float, what: str) -> int:
    """The placements of a grid of ``step`` over ``span`` m (both ends counted); more than
    :data:`MAX_PLACEMENTS` raise :class:`PlacementSpecError` on ``key``, ``what`` naming them."""
    count = math.floor(span / step) + 1
    if count > MAX_PLACEMENTS:
        raise PlacementSpecError(
            _key(key), f"{step:g} m gives {count:.3g} {what}, more than {MAX_PLACEMENTS:,}")
    return count


def _check_sizes(problem: PlacementProblem) -> None:
    """The size limits of the module docstring (search and plots)."""
    search, plots = problem.search, problem.plots
    total = problem.placement.total_length
    coarse = _placement_count("search.parameter_step", total, search.parameter_step,
                              f"placements over the {total:g} m of walls")
    fine = 0
    if search.refine_step < search.parameter_step:
        span = (2 * search.refine_window + 1) * search.parameter_step
        fine = _placement_count("search.refine_step", span, search.refine_step,
                                "fine placements around each optimum")
    poses = problem.workspace.check_poses().shape[0]
    evaluations = poses * (coarse + 2 * len(problem.prioritisations) * fine)
    if evaluations > MAX_POSE_EVALUATIONS:
        raise PlacementSpecError(
            _key("search.parameter_step"),
            f"the search would evaluate {evaluations:.3g} poses ({poses} check poses x "
            f"{coarse} coarse and {fine} fine placements per optimum), more than "
            f"{MAX_POSE_EVALUATIONS:,}: coarsen the grid or the steps")
    if plots.enabled:
        corners = [problem.placement.walls.reshape(-1, 2)]
        corners += [reference.exit_points[:, :2] for reference in problem.references]
        reach = np.abs(np.vstack(corners)).max(axis=0)
        cells = np.prod(np.floor(2.0 * reach / plots.map_spacing) + 1.0)
        levels = 2.0 * math.floor(plots.map_yaw_max / plots.map_yaw_step + 1e-9) + 1.0
        if cells * levels > MAX_MAP_POSES:
            raise PlacementSpecError(_key("plots.map_spacing"),
                                     f"a workspace map at {plots.map_spacing:g} m and "
                                     f"{math.degrees(plots.map_yaw_step):g} deg would check "
                                     f"{cells * levels:.3g} poses, more than {MAX_MAP_POSES:,}")


def _read_references(params, count: int):
    names = _wrap(get_str_array, params, "references", [])
    references = []
    for name in names:
        columns = [_wrap(get_float_array, params, f"{name}.exit_{axis}", length=count)
                   for axis in ("x", "y")]
        columns.append(_wrap(get_float_array, params, f"{name}.exit_z", [0.0] * count,
                             length=count))
        references.append(ReferenceConfiguration(name, np.column_stack(columns)))
    pose_names = _wrap(get_str_array, params, "reference_poses", [])
    poses = []
    for name in pose_names:
        configuration = _wrap(get_str, params, f"{name}.configuration")
        if configuration not in names:
            raise PlacementSpecError(_key(f"{name}.configuration"),
                                     f"'{configuration}' is not one of the references {names}")
        pose = np.array(_wrap(get_float_array, params, f"{name}.pose", length=3))
        poses.append(ReferencePose(name, configuration, pose))
    return tuple(references), tuple(poses)


def problem_from_params(params: Mapping[str, Any]) -> PlacementProblem:
    """The placement problem held in flat parameters ``placement_problem.*`` (module docstring)."""
    name = _wrap(get_str, params, "name", "placement")
    dofs = _wrap(get_str_array, params, "controlled_dofs", min_length=2)
    if any(dof not in PLANAR_DOFS for dof in dofs) or "x" not in dofs or "y" not in dofs:
        raise PlacementSpecError(_key("controlled_dofs"),
                                 f"the placement tool is planar: "
                                 f"controlled_dofs must hold x and \"y\" and may hold "
                                 f"yaw (in that order), got {dofs}")
    dofs = [dof for dof in PLANAR_DOFS if dof in dofs]
    cable_names = _wrap(get_str_array, params, "cables", min_length=1)
    count = len(cable_names)
    if count <= len(dofs):
        raise PlacementSpecError(_key("cables"),
                                 f"need more cables than controlled DOFs (n > m = {len(dofs)}), "
                                 f"got {count}")
    anchors = np.array([_wrap(get_float_array, params, f"{cable}.anchor", length=3)
                        for cable in cable_names])
    prioritisation_names = _wrap(get_str_array, params, "prioritisations", min_length=1)
    references, reference_poses = _read_references(params, count)
    plots = PlotSettings(
        _wrap(get_bool, params, "plots.enabled", True),
        _wrap(get_positive_float, params, "plots.map_spacing", 0.2),
        math.radians(_wrap(get_positive_float, params, "plots.map_yaw_step_deg", 2.0)),
        math.radians(_wrap(get_float, params, "plots.map_yaw_max_deg", 30.0, minimum=0.0,
                           maximum=180.0)))
    problem = PlacementProblem(
        name=name,
        controlled_dofs=tuple(dofs),
        cable_names=tuple(cable_names),
        anchors=anchors,
        cost=_read_cost(params, count),
        workspace=_read_workspace(params),
        wrench=_read_wrench(params, len(dofs)),
        placement=_read_placement(params, anchors),
        hull=_read_hull(params, anchors),
        prioritisations=tuple(_read_weights(params, item, len(dofs))
                              for item in prioritisation_names),
        search=_read_search(params),
        references=references,
        reference_poses=reference_poses,
        plots=plots,
    )
    _check_sizes(problem)
    return problem


def load_problem(path: str | Path) -> PlacementProblem:
    """Read and validate a placement problem file (ROS 2 parameter YAML, ``/**`` section)."""
    params = load_parameter_file(path)
    if not any(key.startswith(ROOT + ".") for key in params):
        raise PlacementSpecError(ROOT, f"{path} has no '{ROOT}' parameters")
    return problem_from_params(params)
