"""Wrench feasibility (J-2 Definition 1, Proposition 1): the exact null-line margin against an
independent LP, the LP path (n > m + 1, rank-deficient W), and J-2 Example 1."""
import math
from pathlib import Path

import numpy as np
from scipy.optimize import lsq_linear
import pytest

from reathm_allocation.kinematics import structure_matrix
from reathm_allocation.placement.feasibility import (
    box_vertices,
    lp_vertex_margin,
    pose_feasibility,
    sign_pattern,
    vertex_margins,
)
from reathm_allocation.placement.spec import load_problem

J2 = "config/placement/j2_barge.yaml"


def test_box_vertices_are_the_2_to_the_m_corners():
    vertices, signs = box_vertices([-12.0, -8.0, -2.0], [12.0, 8.0, 2.0])
    assert vertices.shape == (8, 3)
    assert {sign_pattern(row) for row in signs} == {
        "(" + ",".join(item) + ")" for item in
        [(a, b, c) for a in "-+" for b in "-+" for c in "-+"]}
    np.testing.assert_allclose(np.abs(vertices), [[12.0, 8.0, 2.0]] * 8)
    np.testing.assert_array_equal(np.sign(vertices), signs)


def test_null_line_margins_agree_with_linear_programming():
    rng = np.random.default_rng(7)
    W = rng.normal(size=(40, 3, 4))
    vertices = rng.normal(scale=30.0, size=(40, 5, 3))
    fast = vertex_margins(W, vertices, 1.0, 50.0)
    reference = np.array([[lp_vertex_margin(W[p], v, 1.0, 50.0) for v in vertices[p]]
                          for p in range(40)])
    assert np.any(reference < 0.0) and np.any(reference > 0.0)      # both outcomes are exercised
    np.testing.assert_allclose(fast, reference, atol=1e-7)


def test_margin_is_the_force_clearance_of_the_best_allocation():
    rng = np.random.default_rng(11)
    W = rng.normal(size=(3, 4))
    force = rng.uniform(5.0, 45.0, size=4)
    margin = vertex_margins(W, (W @ force)[None], 1.0, 50.0)[0]
    # The given force is one allocation, so the margin is at least its own clearance.
    assert margin >= min(force.min() - 1.0, 50.0 - force.max()) - 1e-9
    assert margin <= (50.0 - 1.0) / 2.0 + 1e-9


def _box_meets_wrench(W, vertex, low, high):
    """Whether some f with low <= f <= high gives W f = vertex: bounded least squares (an
    independent solver from the margins' linear programs)."""
    result = lsq_linear(W, vertex, bounds=(low, high), tol=1e-12, lsmr_tol="auto")
    return np.linalg.norm(W @ result.x - vertex) <= 1e-6 * (1.0 + np.linalg.norm(vertex))


def test_more_cables_margins_are_the_largest_clearance_that_still_meets_the_wrench():
    rng = np.random.default_rng(3)
    W = rng.normal(size=(6, 3, 6))
    vertices = rng.normal(scale=20.0, size=(6, 2, 3))
    margins = vertex_margins(W, vertices, [1.0] * 6, [50.0] * 6)
    for p in range(6):
        for v in range(2):
            margin = margins[p, v]
            assert -49.0 < margin < 24.5
            # The margin is met with a clearance of margin - 1e-4 on every cable, but not with
            # margin + 1e-4: it is the largest such clearance (module docstring).
            assert _box_meets_wrench(W[p], vertices[p, v], 1.0 + margin - 1e-4,
                                     50.0 - margin + 1e-4)
            assert not _box_meets_wrench(W[p], vertices[p, v], 1.0 + margin + 1e-4,
                                         50.0 - margin - 1e-4)


def test_rank_deficient_structure_matrix():
    # All cables along x: only wrenches (w_x, 0, 0) are producible.
    W = np.array([[1.0, 1.0, -1.0, -1.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    margins = vertex_margins(W, np.array([[5.0, 0.0, 0.0], [5.0, 1.0, 0.0]]), 1.0, 50.0)
    # f1 + f2 - f3 - f4 = 5 within [1 + t, 50 - t]: best t with f1 = f2 = 3.5 + t, f3 = f4 = 1 + t.
    assert margins[0] == pytest.approx(23.25, abs=1e-7)
    assert margins[1] == -math.inf


@pytest.fixture(scope="module")
def problem():
    return load_problem(Path(__file__).resolve().parents[1] / J2)


def example_1(problem, name):
    reference = next(item for item in problem.reference_poses if item.name == name)
    exit_points = problem.reference(reference.configuration).exit_points
    pose = reference.pose
    W = structure_matrix(np.array([pose[0], pose[1], 0.0, 0.0, 0.0, pose[2]]), exit_points,
                         problem.anchors, problem.dof_indices)
    return W, pose


def test_j2_example_1_platform_configuration_1_is_wrench_feasible(problem):
    W, pose = example_1(problem, "platform_configuration_1")
    lower, upper = problem.wrench.box(pose)
    check = pose_feasibility(W, lower, upper, 1.0, 50.0, pose)
    assert check.feasible and not check.failing
    # Symmetric pose: all eight vertices equally far inside (f'* = 11.40 N is symmetric too).
    assert check.margin == pytest.approx(17.41, abs=0.01)


def test_j2_example_1_platform_configuration_2_is_not(problem):
    W, pose = example_1(problem, "platform_configuration_2")
    lower, upper = problem.wrench.box(pose)  # eq. (15) at eta_3 = (1.9, -0.7, -0.15)
    np.testing.assert_allclose(lower, [-15.8, -7.3, -1.85])
    np.testing.assert_allclose(upper, [8.2, 8.7, 2.15])
    check = pose_feasibility(W, lower, upper, 1.0, 50.0, pose)
    assert not check.feasible
    assert {vertex.signs for vertex in check.failing} == {"(+,-,-)", "(+,+,-)"}
    # The paper (Fig. 10) counts three vertices outside W_fe: that is the box of eq. (15) at
    # eta = 0, i.e. without its pose dependence.
    lower, upper = problem.wrench.box(np.zeros(3))
    at_origin = pose_feasibility(W, lower, upper, 1.0, 50.0, pose)
    assert {vertex.signs for vertex in at_origin.failing} == {"(+,-,-)", "(+,-,+)", "(+,+,-)"}
    for vertex in check.failing + at_origin.failing:
        assert lp_vertex_margin(W, vertex.wrench, 1.0, 50.0) < 0.0
