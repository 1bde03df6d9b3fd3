"""J-2 Procedure 1, step 2: the placement that minimises the global measure k (eq. (7)) subject
to N_req subset of N (Proposition 1 over the grid), no cable collision (Algorithm 1) and the
placement constraints (eqs. (9)-(13): the placement is one parameter l_pa along the walls).

Each placement is evaluated once (feasibility margins, collision clearance, and the mean of
the weight-free terms of eq. (8) over the K cells); every prioritisation's k follows from those
means by a dot product (performance module docstring), so the three J-2 prioritisations cost
one search. The search is a grid over l_pa of ``search.parameter_step``, then a finer grid of
``search.refine_step`` around each class optimum (uncrossed and crossed) of each
prioritisation. Placements are independent: with workers > 1 they are spread over processes.
"""
from __future__ import annotations

import math
import multiprocessing
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from reathm_allocation.kinematics import KinematicsError
from reathm_allocation.placement.collision import check_collisions
from reathm_allocation.placement.feasibility import structure_matrices, workspace_margins
from reathm_allocation.placement.performance import AllocationFailure, workspace_terms
from reathm_allocation.placement.spec import PerformanceWeights, PlacementProblem

__all__ = [
    "NoAdmissiblePlacement",
    "WorkspaceGrid",
    "PlacementEvaluation",
    "ClassOptimum",
    "PrioritisationResult",
    "SearchResult",
    "ProgressBar",
    "evaluate_configuration",
    "evaluate_placement",
    "evaluate_placements",
    "search_placements",
]


class NoAdmissiblePlacement(ValueError):
    """No placement meets N_req subset of N and collision freedom; ``evaluations`` holds what
    was evaluated (with the reasons)."""

    def __init__(self, message: str, evaluations: Sequence["PlacementEvaluation"] = ()):
        super().__init__(message)
        self.evaluations = tuple(evaluations)


@dataclass(frozen=True)
class WorkspaceGrid:
    """The discretised N_req: the K cost cells (eq. (7)) and the poses checked for wrench
    feasibility and collisions (the cells plus the boundary poses)."""

    cells: np.ndarray
    check_poses: np.ndarray

    @classmethod
    def of(cls, problem: PlacementProblem) -> "WorkspaceGrid":
        cells = problem.workspace.cells()
        return cls(cells, np.vstack([cells, problem.workspace.boundary_poses()]))


@dataclass(frozen=True)
class PlacementEvaluation:
    """One actuator configuration assessed over N_req.

    parameter: l_pa (None for a fixed reference configuration); lead_exit: (x_act, y_act).
    min_margin: smallest wrench feasibility margin over the check poses (N; < 0: N_req not in
        N), at min_margin_pose; infeasible_poses: how many check poses are not wrench feasible.
    min_clearance: smallest Algorithm 1 distance (m) at min_clearance_pose.
    mean_terms: mean over the K cells of the weight-free terms of eq. (8), (1 + 3m,), or None
        when the costs were not computed (inadmissible placement).
    """

    label: str
    parameter: float | None
    lead_exit: np.ndarray | None
    exit_points: np.ndarray
    crossed: bool | None
    admissible: bool
    reason: str
    min_margin: float
    min_margin_pose: np.ndarray | None
    infeasible_poses: int
    min_clearance: float
    min_clearance_pose: np.ndarray | None
    mean_terms: np.ndarray | None

    def global_measure(self, weights: PerformanceWeights) -> float:
        """k of eq. (7) for these weights (nan without costs)."""
        if self.mean_terms is None:
            return math.nan
        return float(weights.stacked() @ self.mean_terms)


def evaluate_configuration(problem: PlacementProblem, exit_points: np.ndarray,
                           grid: WorkspaceGrid | None = None,
                           *, label: str = "", parameter: float | None = None, lead_exit=None,
                           crossed: bool | None = None,
                           cost_when_inadmissible: bool = False) -> PlacementEvaluation:
    """Feasibility (Proposition 1), collisions (Algorithm 1) and the eq. (8) terms over N_req
    for fixed exit points (n, 3). Never raises for a geometric failure: a zero-length cable, a
    collision or a wrench-infeasible pose make the evaluation inadmissible with the reason."""
    grid = grid or WorkspaceGrid.of(problem)
    exit_points = np.asarray(exit_points, dtype=float)
    reasons = []
    margin, margin_pose, infeasible = math.nan, None, 0
    clearance, clearance_pose = math.nan, None

    collisions = check_collisions(problem, exit_points, grid.check_poses)
    clearances = collisions.clearance
    worst = int(np.argmin(clearances))
    clearance, clearance_pose = float(clearances[worst]), grid.check_poses[worst]
    if collisions.collides.any():
        reasons.append(f"cable collision at {int(collisions.collides.sum())} of "
                       f"{len(grid.check_poses)} poses "
                       f"(closest: {collisions.describe(worst)} at pose (x, y, yaw) = "
                       f"{_pose_text(clearance_pose)})")
    try:
        matrices = structure_matrices(problem, exit_points, grid.check_poses)
    except KinematicsError as error:
        reasons.append(f"a cable has zero length: {error}")
        matrices = None
    if matrices is not None:
        margins = workspace_margins(problem, grid.check_poses, matrices)
        worst = int(np.argmin(margins))
        margin, margin_pose = float(margins[worst]), grid.check_poses[worst]
        infeasible = int(np.count_nonzero(margins < 0.0))
        if infeasible:
            reasons.append(f"N_req is not inside the wrench-feasible workspace N: {infeasible} of "
                           f"{len(grid.check_poses)} poses are not wrench feasible "
                           f"(worst margin {margin:.3g} N "
                           f"at pose (x, y, yaw) = {_pose_text(margin_pose)})")
    mean_terms = None
    if matrices is not None and (not reasons or cost_when_inadmissible):
        try:
            mean_terms = workspace_terms(problem, exit_points, grid.cells).mean(axis=0)
        except (AllocationFailure, KinematicsError) as error:
            reasons.append(f"the performance measure is undefined: {error}")
    return PlacementEvaluation(label, parameter,
                               None if lead_exit is None else np.asarray(lead_exit, dtype=float),
                               exit_points, crossed, not reasons, "; ".join(reasons), margin,
                               margin_pose, infeasible, clearance, clearance_pose, mean_terms)


def _pose_text(pose) -> str:
    return f"({pose[0]:.3f}, {pose[1]:.3f}, {math.degrees(pose[2]):.2f} deg)"


def evaluate_placement(problem: PlacementProblem, parameter: float,
                       grid: WorkspaceGrid | None = None) -> PlacementEvaluation:
    """evaluate_configuration for the exit points of eq. (9) at l_pa."""
    placement = problem.placement
    lead = placement.lead_exit(parameter)
    return evaluate_configuration(problem, placement.exit_points(parameter), grid,
                                  label=f"l_pa = {parameter:.4f}", parameter=float(parameter),
                                  lead_exit=lead, crossed=placement.is_crossed(parameter))


# --------------------------------------------------------------------------- parallel evaluation

_WORKER_STATE: dict = {}


def _worker_start(problem: PlacementProblem) -> None:
    _WORKER_STATE["problem"] = problem
    _WORKER_STATE["grid"] = WorkspaceGrid.of(problem)


def _worker_evaluate(parameter: float) -> PlacementEvaluation:
    return evaluate_placement(_WORKER_STATE["problem"], parameter, _WORKER_STATE["grid"])


class ProgressBar:
    """A plain progress bar on stderr: redrawn in place on a terminal, one line per 10 %
    elsewhere."""

    def __init__(self, total: int, label: str, enabled: bool = True, stream=None, width: int = 30):
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.width = width
        self.done = 0
        self.started = time.perf_counter()
        self._interactive = bool(getattr(self.stream, "isatty", lambda: False)())
        self._reported_decile = -1
        self._draw()

    def update(self, count: int = 1) -> None:
        self.done = min(self.done + count, self.total)
        self._draw()

    def _draw(self) -> None:
        if not self.enabled:
            return
        fraction = self.done / self.total
        elapsed = time.perf_counter() - self.started
        filled = int(round(self.width * fraction))
        line = (f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] "
                f"{self.done}/{self.total} "
                f"{elapsed:6.1f} s")
        if self._interactive:
            self.stream.write("\r" + line + ("\n" if self.done >= self.total else ""))
            self.stream.flush()
        else:
            decile = int(10 * fraction)
            if decile != self._reported_decile:
                self._reported_decile = decile
                self.stream.write(line + "\n")
                self.stream.flush()


def evaluate_placements(problem: PlacementProblem, parameters: Sequence[float], workers: int = 1,
                        progress: bool = False, label: str = "placements",
                        grid: WorkspaceGrid | None = None) -> list[PlacementEvaluation]:
    """evaluate_placement at every l_pa, on ``workers`` processes; results in input order."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    parameters = [float(value) for value in parameters]
    bar = ProgressBar(len(parameters), label, enabled=progress)
    if workers == 1 or len(parameters) <= 1:
        grid = grid or WorkspaceGrid.of(problem)
        results = []
        for parameter in parameters:
            results.append(evaluate_placement(problem, parameter, grid))
            bar.update()
        return results
    context = multiprocessing.get_context("spawn")
    results: dict[int, PlacementEvaluation] = {}
    with context.Pool(min(workers, len(parameters)), initializer=_worker_start,
                      initargs=(problem,)) as pool:
        for index, evaluation in pool.imap_unordered(_indexed_evaluate,
                                                     list(enumerate(parameters))):
            results[index] = evaluation
            bar.update()
    return [results[index] for index in range(len(parameters))]


def _indexed_evaluate(item: tuple[int, float]) -> tuple[int, PlacementEvaluation]:
    return item[0], _worker_evaluate(item[1])


# --------------------------------------------------------------------------- search


@dataclass(frozen=True)
class ClassOptimum:
    """The best admissible placement of one crossing class for one prioritisation."""

    crossed: bool
    evaluation: PlacementEvaluation
    global_measure: float


@dataclass(frozen=True)
class PrioritisationResult:
    """The optimum of one set of weights: the best placement of each class."""

    weights: PerformanceWeights
    uncrossed: ClassOptimum | None
    crossed: ClassOptimum | None

    @property
    def optimum(self) -> ClassOptimum:
        candidates = [item for item in (self.uncrossed, self.crossed) if item is not None]
        return min(candidates, key=lambda item: item.global_measure)

    @property
    def runner_up(self) -> ClassOptimum | None:
        """The best placement of the other crossing class (None when that class has none)."""
        other = self.uncrossed if self.optimum.crossed else self.crossed
        return other


@dataclass(frozen=True)
class SearchResult:
    """Everything the search evaluated, and the optimum of each prioritisation."""

    evaluations: tuple[PlacementEvaluation, ...]         # coarse and refined, sorted by l_pa
    prioritisations: tuple[PrioritisationResult, ...]
    cell_count: int
    check_pose_count: int
    coarse_count: int
    refined_count: int
    elapsed: float
    counts: dict = field(default_factory=dict)


def _class_optima(evaluations: Iterable[PlacementEvaluation], weights: PerformanceWeights):
    best: dict[bool, tuple[float, PlacementEvaluation] | None] = {False: None, True: None}
    for evaluation in evaluations:
        if not evaluation.admissible:
            continue
        value = evaluation.global_measure(weights)
        current = best[evaluation.crossed]
        if current is None or value < current[0]:
            best[evaluation.crossed] = (value, evaluation)
    return best


def _parameter_grid(start: float, stop: float, step: float) -> np.ndarray:
    count = int(math.floor((stop - start) / step + 1e-9)) + 1
    values = np.round(start + step * np.arange(count), 9)
    if stop - values[-1] > 1e-9 * max(1.0, abs(stop)):
        values = np.append(values, stop)
    return values


def _summarise_reasons(evaluations: Sequence[PlacementEvaluation]) -> dict[str, int]:
    counts = {"admissible": 0, "wrench_infeasible": 0, "collision": 0, "zero_length_cable": 0,
              "cost_undefined": 0}
    for evaluation in evaluations:
        if evaluation.admissible:
            counts["admissible"] += 1
        if "collision" in evaluation.reason:
            counts["collision"] += 1
        if "wrench-feasible" in evaluation.reason:
            counts["wrench_infeasible"] += 1
        if "zero length" in evaluation.reason:
            counts["zero_length_cable"] += 1
        if "undefined" in evaluation.reason:
            counts["cost_undefined"] += 1
    return counts


def search_placements(problem: PlacementProblem, workers: int = 1,
                      progress: bool = False) -> SearchResult:
    """Procedure 1 step 2 over l_pa (module docstring). Raises NoAdmissiblePlacement, with the
    reasons counted, when no placement of the coarse grid is admissible."""
    started = time.perf_counter()
    placement = problem.placement
    settings = problem.search
    grid = WorkspaceGrid.of(problem)
    coarse_parameters = _parameter_grid(0.0, placement.total_length, settings.parameter_step)
    coarse = evaluate_placements(problem, coarse_parameters, workers, progress, "coarse search",
                                 grid)
    counts = _summarise_reasons(coarse)
    if counts["admissible"] == 0:
        raise NoAdmissiblePlacement(
            f"no placement meets the requirements (N_req inside N, no cable collision): "
            f"of {len(coarse)} placements "
            f"along the walls, {counts['wrench_infeasible']} are not wrench feasible over N_req, "
            f"{counts['collision']} have cable collisions, "
            f"{counts['zero_length_cable']} have a zero-length cable, "
            f"{counts['cost_undefined']} have an undefined performance measure. "
            f"First reason: {coarse[0].reason}",
            coarse)

    known = {round(evaluation.parameter, 9) for evaluation in coarse}
    refine: set[float] = set()
    window = settings.refine_window * settings.parameter_step
    for weights in problem.prioritisations:
        for item in _class_optima(coarse, weights).values():
            if item is None or settings.refine_step >= settings.parameter_step:
                continue
            centre = item[1].parameter
            low, high = max(0.0, centre - window), min(placement.total_length, centre + window)
            for value in _parameter_grid(low, high, settings.refine_step):
                key = round(float(value), 9)
                if key not in known:
                    refine.add(key)
    refined = (evaluate_placements(problem, sorted(refine), workers, progress, "refinement   ",
                                   grid)
               if refine else [])
    evaluations = tuple(sorted(list(coarse) + list(refined), key=lambda item: item.parameter))

    results = []
    for weights in problem.prioritisations:
        best = _class_optima(evaluations, weights)
        results.append(PrioritisationResult(
            weights,
            None if best[False] is None else ClassOptimum(False, best[False][1], best[False][0]),
            None if best[True] is None else ClassOptimum(True, best[True][1], best[True][0])))
    return SearchResult(evaluations, tuple(results), len(grid.cells), len(grid.check_poses),
                        len(coarse), len(refined), time.perf_counter() - started, counts)
