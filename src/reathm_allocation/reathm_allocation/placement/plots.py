"""PNG figures of a placement run, after J-2 Figs. 11-14 (matplotlib, Agg backend).

* wrench_feasible_workspace: the map of J-2 Fig. 11 (largest feasible |yaw| per (x, y) cell)
  with the cables at eta = 0 and the outline of N_req,xy;
* cost_maps: the four terms of eq. (8) over N_req,xy at yaw = 0 (J-2 Fig. 12);
* cost_curve: the global measure k of eq. (7) over l_pa per prioritisation, with both class
  optima marked and the inadmissible placements shaded (J-2 Fig. 13);
* geometry: the basin walls, the platform and the optimal cables of each prioritisation,
  uncrossed black and crossed grey (J-2 Fig. 14).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from reathm_allocation.placement.feasibility import FeasibilityMap  # noqa: E402
from reathm_allocation.placement.search import SearchResult  # noqa: E402
from reathm_allocation.placement.spec import PlacementProblem  # noqa: E402

__all__ = ["plot_feasibility_maps", "plot_cost_maps", "plot_cost_curve", "plot_geometry"]

TERM_LABELS = ("$c_{pg}$ (tension distribution)", "$c_{p1}$ (load vector sensitivity)",
               "$c_{p2}$ (motion sensitivity)", "$c_{p3}$ (kinematic mapping sensitivity)")


def _cables(axis, problem: PlacementProblem, exit_points: np.ndarray, colour="k", width=1.0,
            label=None) -> None:
    anchors = problem.anchors
    for index, (anchor, exit_point) in enumerate(zip(anchors, exit_points)):
        axis.plot([anchor[0], exit_point[0]], [anchor[1], exit_point[1]], color=colour, lw=width,
                  label=label if index == 0 else None)
    hull = np.vstack([problem.hull.vertices[:, :2], problem.hull.vertices[:1, :2]])
    axis.plot(hull[:, 0], hull[:, 1], color="0.3", lw=1.5)


def _workspace_outline(axis, problem: PlacementProblem, colour="tab:blue") -> None:
    angles = np.linspace(0.0, 2.0 * np.pi, 200)
    half = problem.workspace.semi_axes()
    centre = problem.workspace.centre
    axis.plot(centre[0] + half[0] * np.cos(angles), centre[1] + half[1] * np.sin(angles),
              color=colour, lw=1.0, ls="--")


def _walls(axis, problem: PlacementProblem) -> None:
    placement = problem.placement
    for wall in placement.walls:
        for sign_x in (1.0, -1.0):
            axis.plot(sign_x * wall[:, 0], wall[:, 1], color="0.2", lw=3)
    for line in placement.exit_lines:
        axis.plot(line[:, 0], line[:, 1], color="tab:orange", lw=1, ls=":")


def _plan_axes(axis) -> None:
    """The basin seen from above: x and y in metres."""
    axis.set_xlabel("x (m)")
    axis.set_ylabel("y (m)")


def _save(figure, path: Path, title: str, dpi: int = 110) -> Path:
    """Title, lay out, write and close ``figure``; returns ``path``."""
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=dpi)
    plt.close(figure)
    return path


def plot_feasibility_maps(path: Path, problem: PlacementProblem,
                          maps: Sequence[tuple[str, np.ndarray, FeasibilityMap]]) -> Path:
    """J-2 Fig. 11 for each (title, exit points, map)."""
    count = len(maps)
    columns = min(count, 2)
    rows = math.ceil(count / columns)
    figure, axes = plt.subplots(rows, columns, figsize=(6.5 * columns, 4.2 * rows), squeeze=False)
    top = math.degrees(problem.plots.map_yaw_max)
    for axis, (title, exit_points, feasibility) in zip(axes.ravel(), maps):
        degrees = np.where(feasibility.yaw_extent >= 0.0, np.degrees(feasibility.yaw_extent),
                           np.nan)
        mesh = axis.pcolormesh(feasibility.xs, feasibility.ys, degrees.T, shading="nearest",
                               cmap="viridis", vmin=0.0, vmax=top)
        figure.colorbar(mesh, ax=axis, label="feasible for |yaw| <= (deg)")
        _cables(axis, problem, exit_points)
        _workspace_outline(axis, problem, colour="w")
        axis.set_aspect("equal")
        axis.set_title(title, fontsize=9)
        _plan_axes(axis)
    for axis in axes.ravel()[count:]:
        axis.axis("off")
    return _save(figure, path, "Wrench-feasible workspace N (J-2 Fig. 11)")


def plot_cost_maps(path: Path, problem: PlacementProblem,
                   maps: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]]) -> Path:
    """J-2 Fig. 12: for each (title, exit points, xy points (J, 2), weighted terms (J, 4))."""
    figure, axes = plt.subplots(len(maps), 4, figsize=(16, 3.4 * len(maps)), squeeze=False)
    for row, (title, exit_points, points, weighted) in enumerate(maps):
        for column in range(4):
            axis = axes[row, column]
            scatter = axis.scatter(points[:, 0], points[:, 1], c=weighted[:, column], s=12,
                                   marker="s", cmap="viridis")
            figure.colorbar(scatter, ax=axis)
            _cables(axis, problem, exit_points, width=0.8)
            _workspace_outline(axis, problem)
            half = problem.workspace.semi_axes()
            axis.set_xlim(-1.3 * half[0], 1.3 * half[0])
            axis.set_ylim(-1.3 * max(half[1], 1.0), 1.3 * max(half[1], 1.0))
            axis.set_aspect("equal")
            axis.set_title(f"{title}\n{TERM_LABELS[column]}", fontsize=8)
    return _save(figure, path, f"Cost terms of eq. (8) over N_req,xy at yaw = 0, "
                               f"weights '{problem.prioritisations[0].name}' (J-2 Fig. 12)",
                 dpi=100)


def plot_cost_curve(path: Path, problem: PlacementProblem, result: SearchResult) -> Path:
    """J-2 Fig. 13: k over l_pa, one panel per prioritisation."""
    evaluations = result.evaluations
    parameters = np.array([item.parameter for item in evaluations])
    admissible = np.array([item.admissible for item in evaluations])
    crossing = next((item.parameter for item in evaluations if item.crossed), None)
    count = len(result.prioritisations)
    figure, axes = plt.subplots(count, 1, figsize=(8, 2.8 * count), squeeze=False)
    for axis, prioritisation in zip(axes[:, 0], result.prioritisations):
        values = np.array([item.global_measure(prioritisation.weights) for item in evaluations])
        values = np.where(admissible, values, np.nan)
        axis.plot(parameters, values, color="tab:blue", lw=1.2)
        low, high = np.nanmin(values), np.nanmax(values)
        for index in np.flatnonzero(~admissible):
            axis.axvspan(parameters[index] - 0.5 * problem.search.parameter_step,
                         parameters[index] + 0.5 * problem.search.parameter_step,
                         color="0.9", lw=0)
        for optimum, colour, label in ((prioritisation.uncrossed, "k", "uncrossed optimum"),
                                       (prioritisation.crossed, "0.55", "crossed optimum")):
            if optimum is not None:
                axis.plot(optimum.evaluation.parameter, optimum.global_measure, "o", color=colour,
                          ms=8, label=f"{label}: l_pa = {optimum.evaluation.parameter:.2f}, "
                                      f"k = {optimum.global_measure:.2f}")
        if crossing is not None:
            axis.axvline(crossing, color="tab:red", lw=0.8, ls="--")
        axis.set_ylim(low - 0.05 * (high - low), high + 0.05 * (high - low) + 1e-9)
        axis.set_xlim(0.0, problem.placement.total_length)
        axis.set_ylabel("global measure k")
        axis.set_title(prioritisation.weights.name, fontsize=9)
        axis.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("l_pa (m along the walls; grey: inadmissible, red: crossed beyond)")
    return _save(figure, path, "Global performance measure over the placement (J-2 Fig. 13)")


def plot_geometry(path: Path, problem: PlacementProblem, result: SearchResult) -> Path:
    """J-2 Fig. 14: the optimal placements of each prioritisation in the basin."""
    count = len(result.prioritisations)
    figure, axes = plt.subplots(count, 1, figsize=(8, 3.8 * count), squeeze=False)
    for axis, prioritisation in zip(axes[:, 0], result.prioritisations):
        _walls(axis, problem)
        _workspace_outline(axis, problem)
        for optimum, colour in ((prioritisation.uncrossed, "k"), (prioritisation.crossed, "0.6")):
            if optimum is None:
                continue
            lead = optimum.evaluation.lead_exit
            _cables(axis, problem, optimum.evaluation.exit_points, colour=colour, width=1.4,
                    label=f"{'crossed' if optimum.crossed else 'uncrossed'}: (x_act, y_act) = "
                          f"({lead[0]:.2f}, {lead[1]:.2f})")
        axis.set_aspect("equal")
        axis.set_title(prioritisation.weights.name, fontsize=9)
        axis.legend(fontsize=7, loc="lower right")
        _plan_axes(axis)
    return _save(figure, path, "Optimal actuator placement (J-2 Fig. 14)")
