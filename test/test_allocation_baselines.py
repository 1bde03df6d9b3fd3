"""The comparison baselines: C-2 pseudoinverse about the pretension, the 2-norm QP by OSQP and
SLSQP on the cost (5)."""
import numpy as np
import pytest

from reathm_allocation.allocation import AllocationInputError, ForceAllocator
from reathm_allocation.baselines import (
    QuadraticProgramAllocator,
    SlsqpAllocator,
    pseudoinverse_allocation,
)
from reathm_allocation.kinematics import structure_matrix

ANCHORS = np.array([[0.175, 0.95, 0.0], [0.175, -0.95, 0.0],
                    [-0.175, -0.95, 0.0], [-0.175, 0.95, 0.0]])
EXIT_POINTS = np.array([[3.25, 3.25, 0.0], [3.25, -3.25, 0.0],
                        [-3.25, -3.25, 0.0], [-3.25, 3.25, 0.0]])
W = structure_matrix(np.array([0.3, -0.2, 0.0, 0.0, 0.0, 0.05]), EXIT_POINTS, ANCHORS, [0, 1, 5])


def test_pseudoinverse_is_the_least_change_from_the_pretension_when_within_bounds():
    w_ref = np.array([3.0, -2.0, 0.5])
    forces = pseudoinverse_allocation(W, w_ref, 10.0, 1.0, 50.0)
    np.testing.assert_allclose(W @ forces, w_ref, atol=1e-12)
    # The correction lies in the row space of W: orthogonal to every null-space direction.
    null_space = np.linalg.svd(W)[2][3:]
    np.testing.assert_allclose(null_space @ (forces - 10.0), 0.0, atol=1e-12)


def test_pseudoinverse_clips_to_the_bounds_and_then_misses_the_wrench():
    w_ref = np.array([60.0, 0.0, 0.0])
    forces = pseudoinverse_allocation(W, w_ref, 10.0, 1.0, 50.0)
    # C-2's least change from the pretension, before clipping, meets w_ref but asks for less
    # than f_min on some cable; clipping keeps the bounds and gives up the wrench.
    unclipped = 10.0 + np.linalg.pinv(W) @ (w_ref - W @ np.full(4, 10.0))
    np.testing.assert_allclose(W @ unclipped, w_ref, atol=1e-9)
    assert unclipped.min() < 1.0
    np.testing.assert_array_equal(forces, np.clip(unclipped, 1.0, 50.0))
    assert forces.min() == 1.0 and forces.max() <= 50.0
    missed = W @ forces - w_ref
    assert np.linalg.norm(missed) > 1.0
    # The wrench itself is achievable inside the bounds (the QP finds such forces).
    achieved = QuadraticProgramAllocator(1.0, 50.0, 10.0, tolerance=1e-10).solve(W, w_ref)
    assert achieved.feasible
    np.testing.assert_allclose(W @ achieved.forces, w_ref, atol=1e-6)


def test_quadratic_program_meets_the_wrench_within_bounds_and_is_the_projection():
    qp = QuadraticProgramAllocator(1.0, 50.0, 10.0, tolerance=1e-10)
    w_ref = np.array([3.0, -2.0, 0.5])
    solution = qp.solve(W, w_ref)
    assert solution.feasible
    np.testing.assert_allclose(solution.forces,
                               pseudoinverse_allocation(W, w_ref, 10.0, 1.0, 50.0), atol=1e-6)
    hard = qp.solve(W, np.array([35.0, 0.0, 0.0]))   # least-change forces would go below f_min
    assert hard.feasible
    np.testing.assert_allclose(W @ hard.forces, [35.0, 0.0, 0.0], atol=1e-6)
    assert hard.forces.min() >= 1.0 and np.isclose(hard.forces.min(), 1.0, atol=1e-6)
    infeasible = qp.solve(W, np.array([500.0, 0.0, 0.0]))
    assert not infeasible.feasible
    assert np.all(infeasible.forces >= 1.0) and np.all(infeasible.forces <= 50.0)


def test_slsqp_reference_solves_the_same_problem():
    allocator = ForceAllocator(1.0, 50.0, 10.0, 20.0, 0.1, 0.1, tolerance=1e-10)
    w_ref = np.array([3.0, -2.0, 0.5])
    reference = SlsqpAllocator(allocator, tolerance=1e-14).solve(W, w_ref)
    assert reference.feasible
    np.testing.assert_allclose(reference.forces, allocator.solve(W, w_ref).forces, atol=1e-3)
    with pytest.raises(AllocationInputError, match="standard version"):
        SlsqpAllocator(ForceAllocator(1.0, 50.0, 10.0, 20.0, 0.1, 0.1, slack_weights=1.0))
    with pytest.raises(AllocationInputError, match="finite"):
        pseudoinverse_allocation(W, [np.nan, 0.0, 0.0], 10.0, 1.0, 50.0)
