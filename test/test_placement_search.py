"""J-2 Procedure 1 step 2: the search over l_pa. Table 4 at a coarse grid (the full-resolution
case runs through the CLI), the crossed class cheaper, the admissibility reasons, processes."""
import io
from pathlib import Path

import numpy as np
import pytest

from reathm_common.params import load_parameter_file
from reathm_allocation.placement.search import (
    NoAdmissiblePlacement,
    ProgressBar,
    WorkspaceGrid,
    evaluate_configuration,
    evaluate_placement,
    evaluate_placements,
    search_placements,
)
from reathm_allocation.placement.spec import problem_from_params

J2 = Path(__file__).resolve().parents[1] / "config/placement/j2_barge.yaml"

# J-2 Table 4: (x_act, y_act) of the uncrossed and crossed optimum per prioritisation.
TABLE_4 = {
    "prioritisation_1": ((4.86, 3.25), (6.78, -3.25)),
    "prioritisation_2": ((7.01, 3.25), (8.0, -3.22)),
    "prioritisation_3": ((3.28, 3.25), (2.94, -3.25)),
}

COARSE = {"workspace.grid.spacing": 0.5, "workspace.grid.yaw_spacing_deg": 10.0,
          "workspace.grid.boundary_points": 16, "search.parameter_step": 0.5,
          "search.refine_step": 0.1}


def coarse_problem(**overrides):
    params = load_parameter_file(J2)
    params.update({f"placement_problem.{key}": value
                   for key, value in {**COARSE, **overrides}.items()})
    return problem_from_params(params)


@pytest.fixture(scope="module")
def problem():
    return coarse_problem()


@pytest.fixture(scope="module")
def result(problem):
    return search_placements(problem, workers=1)


@pytest.mark.parametrize("name", sorted(TABLE_4))
def test_j2_table_4_at_a_coarse_grid(problem, result, name):
    item = next(entry for entry in result.prioritisations if entry.weights.name == name)
    uncrossed, crossed = TABLE_4[name]
    for optimum, published in ((item.uncrossed, uncrossed), (item.crossed, crossed)):
        assert optimum is not None and optimum.evaluation.admissible
        published_parameter = problem.placement.parameter_of(published)
        # Along the wall (l_pa is the arc length of eq. (13)).
        assert abs(optimum.evaluation.parameter - published_parameter) <= 0.3
        assert optimum.crossed == (published[1] < 0.0) == optimum.evaluation.crossed
    # The paper's finding: the crossed configuration is cheaper in every prioritisation.
    assert item.crossed.global_measure < item.uncrossed.global_measure
    assert item.optimum is item.crossed and item.runner_up is item.uncrossed


def test_the_optimum_is_the_minimum_over_the_admissible_curve(problem, result):
    for item in result.prioritisations:
        values = [(evaluation.global_measure(item.weights), evaluation.parameter)
                  for evaluation in result.evaluations if evaluation.admissible]
        assert min(values)[0] == pytest.approx(item.optimum.global_measure)
        assert min(values)[1] == item.optimum.evaluation.parameter
    parameters = [evaluation.parameter for evaluation in result.evaluations]
    assert (parameters == sorted(parameters) and parameters[0] == 0.0
            and parameters[-1] == pytest.approx(22.5))
    assert result.refined_count > 0 and result.counts["admissible"] > 0


def test_inadmissible_placements_say_why(problem):
    grid = WorkspaceGrid.of(problem)
    shared_exit = evaluate_placement(problem, 0.0, grid)    # cables 1 and 4 share (0, 3.25)
    assert (not shared_exit.admissible and "collision" in shared_exit.reason
            and shared_exit.mean_terms is None)
    middle = evaluate_placement(problem, 11.25, grid)       # all exits at (+-8, 0)
    assert (not middle.admissible and "not wrench feasible" in middle.reason
            and middle.min_margin < 0.0)
    good = evaluate_placement(problem, 15.7, grid)
    assert good.admissible and good.reason == "" and good.min_margin > 0.0
    assert good.min_clearance >= problem.hull.critical_distance


def test_a_zero_length_cable_is_reported_not_raised(problem):
    exit_points = problem.reference("actuator_configuration_1").exit_points.copy()
    exit_points[2] = problem.anchors[2]  # cable 3 ends on its own anchor at eta = 0
    evaluation = evaluate_configuration(problem, exit_points, label="degenerate")
    assert not evaluation.admissible
    assert "zero length" in evaluation.reason and "cable(s) [2]" in evaluation.reason


def test_no_placement_meets_an_unreachable_requirement():
    problem = coarse_problem(**{"wrench_requirement.lower": [-120.0, -8.0, -2.0],
                                "wrench_requirement.upper": [120.0, 8.0, 2.0],
                                "search.parameter_step": 1.5})
    with pytest.raises(NoAdmissiblePlacement,
                       match="no placement meets the requirements") as caught:
        search_placements(problem)
    assert "not wrench feasible" in str(caught.value)
    assert len(caught.value.evaluations) == 16 and not any(item.admissible
                                                           for item in caught.value.evaluations)


def test_processes_give_the_same_evaluations(problem):
    parameters = [0.0, 4.9, 11.25, 15.7]
    serial = evaluate_placements(problem, parameters, workers=1)
    parallel = evaluate_placements(problem, parameters, workers=2)
    for one, other in zip(serial, parallel):
        assert one.parameter == other.parameter and one.reason == other.reason
        if one.mean_terms is None:
            assert other.mean_terms is None
        else:
            np.testing.assert_allclose(one.mean_terms, other.mean_terms, rtol=1e-12)
    with pytest.raises(ValueError, match="workers"):
        evaluate_placements(problem, parameters, workers=0)


def test_progress_bar_reports_to_a_stream():
    stream = io.StringIO()
    bar = ProgressBar(20, "search", stream=stream)
    for _ in range(20):
        bar.update()
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("search [") and "0/20" in lines[0]
    assert lines[-1].split("]")[1].strip().startswith("20/20")
    assert 2 <= len(lines) <= 12  # one line per 10 % off a terminal
    silent = io.StringIO()
    ProgressBar(5, "quiet", enabled=False, stream=silent).update(5)
    assert silent.getvalue() == ""
