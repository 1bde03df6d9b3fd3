"""The performance measure c_p of J-2 eq. (8) and the global measure of eq. (7).

J-2 Table 3 prints the three sensitivity blocks (two decimals) at the two platform
configurations; c_p follows from them with the weights of eq. (17) by hand, which checks the
four terms (1-norms of the kappa-scaled columns) independently of the code. The printed cost
column is g(f'*) itself (see test_allocation_table3.py); c_pg uses g(f'*) - g(f_0)."""
from pathlib import Path

import numpy as np
import pytest

from reathm_allocation.kinematics import structure_matrix_with_derivatives
from reathm_allocation.placement.performance import (
    PoseCostTerms,
    global_measure,
    performance_measure,
    pose_cost_terms,
    weighted_terms,
    workspace_terms,
)
from reathm_allocation.placement.spec import PerformanceWeights, full_pose, load_problem

J2 = Path(__file__).resolve().parents[1] / "config/placement/j2_barge.yaml"

TABLE_3 = {
    (0.0, 0.0, 0.0): dict(
        wrench=[[0.31, 0.42, -0.38], [0.31, -0.42, 0.38],
                [-0.31, -0.42, -0.38], [-0.31, 0.42, 0.38]],
        pose=[[1.33, 3.18, -14.61], [1.33, -3.18, 14.61],
              [-1.33, -3.18, -14.61], [-1.33, 3.18, 14.61]],
        kinematic=[[-4.26, 0.0, 0.0], [0.0, -7.62, 0.0], [0.0, 0.0, -38.32]]),
    (1.9, -0.7, -0.15): dict(
        wrench=[[1.02, 0.39, -1.08], [0.89, -0.6, -0.51], [0.26, -0.36, -1.17], [-0.4, 0.1, 0.5]],
        pose=[[5.42, 1.44, -22.7], [3.4, -2.38, -4.26],
              [-1.08, -3.91, -31.05], [-3.31, 1.68, 22.24]],
        kinematic=[[-7.81, -1.2, -0.15], [-1.2, -5.29, -2.95], [-0.15, -2.95, -39.31]]),
}


@pytest.fixture(scope="module")
def problem():
    return load_problem(J2)


def terms_at(problem, pose):
    allocator = problem.cost.allocator(1e-9)
    exit_points = problem.reference("actuator_configuration_1").exit_points
    W, derivatives = structure_matrix_with_derivatives(full_pose(np.array(pose)), exit_points,
                                                       problem.anchors, problem.dof_indices,
                                                       problem.dof_indices)
    terms, solution = pose_cost_terms(allocator, W, derivatives,
                                      allocator.cable_cost(problem.cost.preferred_force))
    return terms, solution


@pytest.mark.parametrize("pose", sorted(TABLE_3))
@pytest.mark.parametrize("index", [0, 1, 2])
def test_c_p_terms_from_j2_table_3(problem, pose, index):
    weights = problem.prioritisations[index]
    table = {key: np.abs(np.array(value)) for key, value in TABLE_3[pose].items()}
    expected = np.array([
        weights.kappa_1 @ table["wrench"].sum(axis=0),
        weights.kappa_2 @ table["pose"].sum(axis=0),
        weights.kappa_3 @ table["kinematic"].sum(axis=0)])
    # Rounding of Table 3: 0.005 per printed entry, summed over a column, weighted.
    tolerance = 0.005 * np.array([4 * weights.kappa_1.sum(), 4 * weights.kappa_2.sum(),
                                  3 * weights.kappa_3.sum()])
    terms, _ = terms_at(problem, pose)
    computed = weighted_terms(terms.stacked(), weights)
    np.testing.assert_array_less(np.abs(computed[1:] - expected), tolerance + 1e-9)
    assert performance_measure(terms.stacked(), weights) == pytest.approx(computed.sum())


def test_c_pg_is_the_cost_above_the_preferred_forces(problem):
    terms, solution = terms_at(problem, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(solution.forces, 11.404124, atol=1e-5)
    assert terms.cost_excess == pytest.approx(-2.37842 - (-2.35444), abs=2e-5)
    weights = problem.prioritisations[0]
    assert weighted_terms(terms.stacked(), weights)[0] == pytest.approx(10.0 * terms.cost_excess)


def test_measure_is_linear_in_the_weights(problem):
    terms, _ = terms_at(problem, (1.9, -0.7, -0.15))
    stacked = terms.stacked()
    first, second = problem.prioritisations[1], problem.prioritisations[2]
    mixed = PerformanceWeights("mixed", 0.5 * first.kappa_g + 2.0 * second.kappa_g,
                               0.5 * first.kappa_1 + 2.0 * second.kappa_1,
                               0.5 * first.kappa_2 + 2.0 * second.kappa_2,
                               0.5 * first.kappa_3 + 2.0 * second.kappa_3)
    assert performance_measure(stacked, mixed) == pytest.approx(
        0.5 * performance_measure(stacked, first) + 2.0 * performance_measure(stacked, second))
    assert np.allclose(PoseCostTerms.from_stacked(stacked).stacked(), stacked)


def test_global_measure_is_the_cell_mean_and_warm_starts_change_nothing(problem):
    exit_points = problem.reference("actuator_configuration_2").exit_points
    poses = problem.workspace.cells()[::25]
    warm = workspace_terms(problem, exit_points, poses)
    cold = np.array([workspace_terms(problem, exit_points, pose[None])[0] for pose in poses])
    np.testing.assert_allclose(warm, cold, rtol=1e-6, atol=1e-8)
    weights = problem.prioritisations[0]
    values = performance_measure(warm, weights)
    assert global_measure(values) == pytest.approx(values.mean())
    assert weights.stacked() @ warm.mean(axis=0) == pytest.approx(values.mean())
    with pytest.raises(ValueError, match="at least one"):
        global_measure(np.array([]))


def test_negative_weights_are_refused():
    with pytest.raises(ValueError, match="kappa_2"):
        PerformanceWeights("bad", 1.0, np.ones(3), -np.ones(3), np.ones(3))
