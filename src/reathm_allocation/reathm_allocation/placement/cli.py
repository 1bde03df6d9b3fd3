"""reathm-placement: J-2 Procedure 1 as a tool.

    reathm-placement SPEC.yaml --out RESULT.json [--workers N] [--no-plots] [--quiet]

Reads the problem (spec module), reports Proposition 1 at the reference poses (J-2 Example 1),
assesses the reference configurations (J-2 Table 2), searches the placement (J-2 section 4.2)
and writes RESULT.json with the optimum and the runner-up of the other crossing class for each
prioritisation, the cost curve over l_pa and the feasibility margins, and PNGs beside it
(RESULT_wrench_feasible_workspace.png, _cost_maps.png, _cost_curve.png, _geometry.png).

Exit status: 0 on success, 2 for a bad specification or arguments, 3 when no placement meets the
requirements (the JSON is still written, with the reasons). Errors are one line on stderr.

``--out`` is checked before the search starts (not a directory; its directory exists or can be
created). The PNGs and the JSON are written to temporary files beside their targets and renamed
into place together once all are complete, the JSON last: a write that fails leaves neither a
truncated JSON nor new PNGs, and the previous results stay as they were.
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from reathm_common.output import (
    OutputPathError,
    StagedOutputs,
    check_output_directory,
    check_output_file,
)
from reathm_common.params import ParameterError

from reathm_allocation.placement.feasibility import (
    FeasibilityMap,
    feasibility_map,
    pose_feasibility,
    structure_matrices,
)
from reathm_allocation.placement.performance import (
    AllocationFailure,
    weighted_terms,
    workspace_terms,
)
from reathm_allocation.placement.search import (
    NoAdmissiblePlacement,
    PlacementEvaluation,
    SearchResult,
    WorkspaceGrid,
    evaluate_configuration,
    search_placements,
)
from reathm_allocation.placement.spec import PlacementProblem, load_problem

__all__ = ["main", "run"]

EXIT_BAD_INPUT = 2
EXIT_NO_PLACEMENT = 3


def _number(value: float | None):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return None
    return float(value)


def _array(value) -> list | None:
    if value is None:
        return None
    return [_number(item) if np.ndim(item) == 0 else _array(item)
            for item in np.asarray(value, dtype=float)]


def _pose(pose) -> dict | None:
    if pose is None:
        return None
    return {"x": float(pose[0]), "y": float(pose[1]), "yaw_rad": float(pose[2]),
            "yaw_deg": math.degrees(pose[2])}


def _terms(problem: PlacementProblem, mean_terms: np.ndarray | None) -> dict | None:
    if mean_terms is None:
        return None
    m = problem.dof_count
    dofs = list(problem.controlled_dofs)
    return {
        "cost_excess": float(mean_terms[0]),
        "wrench_sensitivity_l1": dict(zip(dofs, map(float, mean_terms[1:1 + m]))),
        "motion_sensitivity_l1": dict(zip(dofs, map(float, mean_terms[1 + m:1 + 2 * m]))),
        "kinematic_sensitivity_l1": dict(zip(dofs, map(float, mean_terms[1 + 2 * m:]))),
    }


def _evaluation(problem: PlacementProblem, evaluation: PlacementEvaluation) -> dict:
    data = {
        "label": evaluation.label,
        "l_pa": _number(evaluation.parameter),
        "lead_exit": None if evaluation.lead_exit is None else {
            "x_act": float(evaluation.lead_exit[0]), "y_act": float(evaluation.lead_exit[1])},
        "crossed": evaluation.crossed,
        "exit_points": _array(evaluation.exit_points),
        "admissible": evaluation.admissible,
        "reason": evaluation.reason,
        "min_feasibility_margin_N": _number(evaluation.min_margin),
        "min_feasibility_margin_pose": _pose(evaluation.min_margin_pose),
        "infeasible_poses": evaluation.infeasible_poses,
        "min_collision_clearance_m": _number(evaluation.min_clearance),
        "min_collision_clearance_pose": _pose(evaluation.min_clearance_pose),
        "mean_terms": _terms(problem, evaluation.mean_terms),
    }
    if evaluation.mean_terms is not None:
        data["global_measure"] = {weights.name: evaluation.global_measure(weights)
                                  for weights in problem.prioritisations}
        data["weighted_terms"] = {
            weights.name: dict(zip(("c_pg", "c_p1", "c_p2", "c_p3"),
                                   map(float, weighted_terms(evaluation.mean_terms, weights))))
            for weights in problem.prioritisations}
    return data


def example_1(problem: PlacementProblem) -> list[dict]:
    """Proposition 1 at each reference pose (J-2 Example 1): every vertex of W_req with its
    sign pattern, wrench and margin, and the failing vertices named."""
    reports = []
    for reference in problem.reference_poses:
        exit_points = problem.reference(reference.configuration).exit_points
        try:
            W = structure_matrices(problem, exit_points, reference.pose[None])[0]
        except ValueError as error:
            reports.append({"name": reference.name, "configuration": reference.configuration,
                            "pose": _pose(reference.pose), "error": str(error)})
            continue
        report = {"name": reference.name, "configuration": reference.configuration,
                  "pose": _pose(reference.pose)}
        report.update(_proposition_1(problem, W, reference.pose, reference.pose))
        if np.any(problem.wrench.pose_gain != 0.0):
            # W_req(0): the box of eq. (15) without its pose dependence (what J-2 Fig. 10 draws).
            report["box_at_origin"] = _proposition_1(problem, W, np.zeros(3), reference.pose)
        reports.append(report)
    return reports


def _proposition_1(problem: PlacementProblem, W: np.ndarray, box_pose: np.ndarray,
                   pose: np.ndarray) -> dict:
    lower, upper = problem.wrench.box(box_pose)
    check = pose_feasibility(W, lower, upper, problem.cost.force_min, problem.cost.force_max, pose)
    return {
        "wrench_box": {"lower": _array(lower), "upper": _array(upper)},
        "wrench_feasible": check.feasible,
        "min_margin_N": _number(check.margin),
        "vertices": [{"signs": vertex.signs, "wrench": _array(vertex.wrench),
                      "margin_N": _number(vertex.margin), "feasible": vertex.feasible}
                     for vertex in check.vertices],
        "failing_vertices": [vertex.signs for vertex in check.failing],
    }


def _prioritisation(problem: PlacementProblem, item) -> dict:
    def optimum(entry):
        if entry is None:
            return None
        data = _evaluation(problem, entry.evaluation)
        data["class"] = "crossed" if entry.crossed else "uncrossed"
        data["value"] = entry.global_measure
        return data

    return {
        "name": item.weights.name,
        "weights": {"kappa_g": item.weights.kappa_g, "kappa_1": _array(item.weights.kappa_1),
                    "kappa_2": _array(item.weights.kappa_2),
                    "kappa_3": _array(item.weights.kappa_3)},
        "optimum": optimum(item.optimum),
        "runner_up": optimum(item.runner_up),
        "uncrossed": optimum(item.uncrossed),
        "crossed": optimum(item.crossed),
    }


def _curve(problem: PlacementProblem, evaluations) -> dict:
    return {
        "l_pa": [float(item.parameter) for item in evaluations],
        "x_act": [float(item.lead_exit[0]) for item in evaluations],
        "y_act": [float(item.lead_exit[1]) for item in evaluations],
        "crossed": [bool(item.crossed) for item in evaluations],
        "admissible": [item.admissible for item in evaluations],
        "reason": [item.reason for item in evaluations],
        "min_feasibility_margin_N": [_number(item.min_margin) for item in evaluations],
        "min_collision_clearance_m": [_number(item.min_clearance) for item in evaluations],
        "global_measure": {weights.name: [_number(item.global_measure(weights))
                                          for item in evaluations]
                           for weights in problem.prioritisations},
    }


# ----------------------------------------------------------------------------- maps for the plots


def _map_job(problem: PlacementProblem, exit_points: np.ndarray) -> FeasibilityMap:
    reach = np.abs(exit_points[:, :2]).max(axis=0)
    return feasibility_map(problem, exit_points, (-reach[0], reach[0]), (-reach[1], reach[1]),
                           problem.plots.map_spacing, problem.plots.map_yaw_step,
                           problem.plots.map_yaw_max)


def _cost_map_job(problem: PlacementProblem, exit_points: np.ndarray):
    points = problem.workspace.xy_cells()
    poses = np.column_stack([points, np.zeros(len(points))])
    try:
        terms = workspace_terms(problem, exit_points, poses)
    except (AllocationFailure, ValueError):
        return points, None
    return points, weighted_terms(terms, problem.prioritisations[0])


def _figures(problem: PlacementProblem, result: SearchResult | None, out: Path, workers: int,
             outputs: StagedOutputs) -> list[str]:
    """Draw the plots into ``outputs`` (staged beside ``out``); the names they will have."""
    from reathm_allocation.placement import plots

    stem = out.with_suffix("")
    written = []
    configurations = [(reference.name, reference.exit_points) for reference in problem.references]
    if result is not None:
        for item in result.prioritisations:
            for entry in (item.uncrossed, item.crossed):
                if entry is not None:
                    lead = entry.evaluation.lead_exit
                    configurations.append((f"{item.weights.name}, "
                                           f"{'crossed' if entry.crossed else 'uncrossed'} "
                                           f"optimum ({lead[0]:.2f}, {lead[1]:.2f})",
                                           entry.evaluation.exit_points))
    references = [(name, points) for name, points in configurations[:len(problem.references)]]
    jobs_map = configurations
    if workers > 1:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            maps = list(pool.map(_map_job, [problem] * len(jobs_map),
                                 [points for _, points in jobs_map]))
            cost_maps = list(pool.map(_cost_map_job, [problem] * len(references),
                                      [points for _, points in references]))
    else:
        maps = [_map_job(problem, points) for _, points in jobs_map]
        cost_maps = [_cost_map_job(problem, points) for _, points in references]
    def staged(suffix: str) -> Path:
        target = Path(f"{stem}_{suffix}.png")
        written.append(str(target))
        return outputs.stage(target)

    plots.plot_feasibility_maps(
        staged("wrench_feasible_workspace"), problem,
        [(name, points, feasibility) for (name, points), feasibility in zip(jobs_map, maps)])
    usable = [(name, points, xy, weighted)
              for (name, points), (xy, weighted) in zip(references, cost_maps)
              if weighted is not None]
    if usable:
        plots.plot_cost_maps(staged("cost_maps"), problem, usable)
    if result is not None:
        plots.plot_cost_curve(staged("cost_curve"), problem, result)
        plots.plot_geometry(staged("geometry"), problem, result)
    return written


# ----------------------------------------------------------------------------- entry points


def run(spec: Path, out: Path, workers: int = 1, plots: bool = True, progress: bool = True) -> int:
    """The tool without argument parsing; returns the exit status."""
    started = time.perf_counter()
    _check_out(out)
    problem = load_problem(spec)
    grid = WorkspaceGrid.of(problem)
    document: dict = {
        "tool": "reathm-placement (J-2 Procedure 1)",
        "spec": str(spec),
        "problem": problem.name,
        "workers": workers,
        "grid": {"cells_K": int(len(grid.cells)), "check_poses": int(len(grid.check_poses)),
                 "spacing_m": problem.workspace.spacing,
                 "yaw_spacing_deg": math.degrees(problem.workspace.yaw_spacing),
                 "boundary_points": problem.workspace.boundary_points,
                 "parameter_step_m": problem.search.parameter_step,
                 "refine_step_m": problem.search.refine_step,
                 "l_pa_range_m": [0.0, problem.placement.total_length]},
    }
    timings: dict[str, float] = {}
    mark = time.perf_counter()
    document["example_1"] = example_1(problem)
    document["reference_configurations"] = [
        _evaluation(problem, evaluate_configuration(problem, reference.exit_points, grid,
                                                    label=reference.name,
                                                    cost_when_inadmissible=True))
        for reference in problem.references]
    timings["references_s"] = time.perf_counter() - mark
    mark = time.perf_counter()
    result: SearchResult | None = None
    status = 0
    try:
        result = search_placements(problem, workers=workers, progress=progress)
    except NoAdmissiblePlacement as error:
        document["error"] = str(error)
        document["cost_curve"] = _curve(problem, error.evaluations)
        status = EXIT_NO_PLACEMENT
    timings["search_s"] = time.perf_counter() - mark
    if result is not None:
        document["search"] = {"coarse_placements": result.coarse_count,
                              "refined_placements": result.refined_count,
                              "coarse_counts": result.counts}
        document["prioritisations"] = [_prioritisation(problem, item)
                                       for item in result.prioritisations]
        document["cost_curve"] = _curve(problem, result.evaluations)
    out.parent.mkdir(parents=True, exist_ok=True)
    with StagedOutputs() as outputs:
        if plots and problem.plots.enabled:
            mark = time.perf_counter()
            document["plots"] = _figures(problem, result, out, workers, outputs)
            timings["plots_s"] = time.perf_counter() - mark
        timings["total_s"] = time.perf_counter() - started
        document["timing"] = timings
        outputs.write_text(out, json.dumps(document, indent=1, allow_nan=False))
    if progress:
        _summary(document, out)
    if status == EXIT_NO_PLACEMENT:
        print(f"reathm-placement: {document['error']}", file=sys.stderr)
    return status


def _check_out(out: Path) -> None:
    """``out`` must be a file path whose directory exists or can be created (OutputPathError)."""
    check_output_directory(out.parent)
    if out.parent.exists():
        check_output_file(out)
    elif out.name in ("", ".", ".."):
        raise OutputPathError(f"{out} does not name a file")


def _summary(document: dict, out: Path) -> None:
    lines = [f"reathm-placement: wrote {out} ({document['timing']['total_s']:.1f} s)"]
    for report in document.get("example_1", []):
        if "error" in report:
            lines.append(f"  {report['name']}: {report['error']}")
            continue
        verdict = "wrench feasible" if report["wrench_feasible"] else \
            f"NOT wrench feasible, failing vertices {', '.join(report['failing_vertices'])}"
        lines.append(f"  {report['name']}: {verdict} (min margin {report['min_margin_N']:.2f} N)")
        if "box_at_origin" in report and not report["box_at_origin"]["wrench_feasible"]:
            lines.append(f"    with W_req(0): failing vertices "
                         f"{', '.join(report['box_at_origin']['failing_vertices'])}")
    for item in document.get("prioritisations", []):
        parts = []
        for key in ("uncrossed", "crossed"):
            entry = item[key]
            if entry is not None:
                parts.append(f"{key} ({entry['lead_exit']['x_act']:.2f}, "
                             f"{entry['lead_exit']['y_act']:.2f}) "
                             f"k = {entry['value']:.2f}")
        lines.append(f"  {item['name']}: " + "; ".join(parts))
    print("\n".join(lines), file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="reathm-placement",
        description="Actuator placement for ReaTHM testing (J-2 Procedure 1).")
    parser.add_argument("spec", type=Path, help="problem specification (ROS 2 parameter YAML)")
    parser.add_argument("--out", type=Path, required=True,
                        help="result JSON; PNG plots are written beside it")
    parser.add_argument("--workers", type=int, default=1,
                        help="processes for the search (default 1)")
    parser.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    arguments = parser.parse_args(argv)
    if arguments.workers < 1:
        parser.error(f"--workers must be >= 1, got {arguments.workers}")
    try:
        return run(arguments.spec, arguments.out, arguments.workers, not arguments.no_plots,
                   not arguments.quiet)
    except (ParameterError, ValueError) as error:
        print(f"reathm-placement: error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:
        print(f"reathm-placement: error: {error.filename or arguments.out}: "
              f"{error.strerror or error}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
