"""The slacked version ([W I][f; s] = w_ref, slack cost kappa (q s^2 + c sqrt(eps + s^2))):
infeasible references give bounded forces and the smallest, prioritised load error instead of
a failure; feasible references are met to within a small error."""
import numpy as np
import pytest
from scipy.optimize import minimize

from reathm_allocation.allocation import ForceAllocator, kkt_residual
from reathm_allocation.kinematics import structure_matrix
from reathm_allocation.sensitivity import allocation_sensitivities

ANCHORS = np.array([[0.175, 0.95, 0.0], [0.175, -0.95, 0.0],
                    [-0.175, -0.95, 0.0], [-0.175, 0.95, 0.0]])
EXIT_POINTS = np.array([[3.25, 3.25, 0.0], [3.25, -3.25, 0.0],
                        [-3.25, -3.25, 0.0], [-3.25, 3.25, 0.0]])
F_MIN, F_MAX = 1.0, 50.0
W = structure_matrix(np.zeros(6), EXIT_POINTS, ANCHORS, [0, 1, 5])
INFEASIBLE = np.array([150.0, -40.0, 20.0])       # far beyond what 4 x 50 N can give in x and yaw


def slacked(weights, **options):
    return ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, slack_weights=weights, **options)


def test_standard_version_cannot_meet_the_infeasible_reference():
    solution = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1).solve(W, INFEASIBLE)
    assert not solution.feasible and not solution.converged
    assert np.all(solution.forces > F_MIN) and np.all(solution.forces < F_MAX)


@pytest.mark.parametrize("weights", [[1.0, 1.0, 1.0], [10.0, 10.0, 0.1], [0.1, 10.0, 10.0]])
def test_infeasible_reference_gives_bounded_forces_and_the_smallest_weighted_error(weights):
    allocator = slacked(weights, tolerance=1e-8)
    solution = allocator.solve(W, INFEASIBLE)
    assert solution.converged and not solution.feasible and solution.slack_active
    assert np.all(solution.forces > F_MIN) and np.all(solution.forces < F_MAX)
    stationarity, primal = kkt_residual(allocator, W, INFEASIBLE, solution)
    assert stationarity < 1e-6 and primal < 1e-9
    np.testing.assert_allclose(solution.load_error, -solution.slack, atol=1e-9)
    # No bounded forces give a smaller slack cost of their load error (up to the small cable
    # cost g(f) that the allocator also minimises): compare with a bounded minimisation of the
    # slack cost alone.
    best = minimize(lambda f: allocator.slack_cost(INFEASIBLE - W @ f), np.full(4, 10.0),
                    bounds=[(F_MIN, F_MAX)] * 4, method="L-BFGS-B",
                    options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10000})
    assert solution.slack_cost <= best.fun * (1 + 1e-4) + 1.0
    assert solution.slack_cost >= best.fun - 1e-6


def test_load_error_goes_to_the_dofs_with_low_weight():
    yaw_cheap = slacked([10.0, 10.0, 0.1]).solve(W, INFEASIBLE)
    surge_cheap = slacked([0.1, 10.0, 10.0]).solve(W, INFEASIBLE)
    assert yaw_cheap.converged and surge_cheap.converged
    # Surge can be given up: then sway and yaw are met exactly and surge takes the whole error.
    assert np.max(np.abs(surge_cheap.load_error[1:])) < 1e-2
    assert abs(surge_cheap.load_error[0]) > abs(yaw_cheap.load_error[0]) + 40.0
    assert abs(yaw_cheap.load_error[2]) > abs(surge_cheap.load_error[2]) + 10.0


def test_feasible_reference_is_met_closely_and_matches_the_standard_version():
    rng = np.random.default_rng(4)
    standard = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, tolerance=1e-10)
    allocator = slacked([1.0, 1.0, 1.0], tolerance=1e-10)
    for _ in range(20):
        w_ref = W @ rng.uniform(3.0, 45.0, 4)
        exact = standard.solve(W, w_ref)
        solution = allocator.solve(W, w_ref)
        assert solution.converged and solution.feasible and not solution.slack_active
        assert solution.load_error_norm < 1e-3
        np.testing.assert_allclose(solution.forces, exact.forces, atol=0.02)


def test_warm_started_trajectory_through_infeasibility_stays_bounded_and_continuous():
    allocator = slacked([1.0, 1.0, 0.5], tolerance=1e-8)
    maxima = {}
    for intervals in (200, 800):
        previous, forces, errors, iterations = None, [], [], []
        for tau in np.linspace(0.0, 1.0, intervals + 1):
            w_ref = np.array([120.0 * tau, 10.0 * np.sin(3.0 * tau), 25.0 * tau ** 2])
            solution = allocator.solve(W, w_ref, warm_start=previous)
            assert solution.converged
            assert np.all(solution.forces > F_MIN) and np.all(solution.forces < F_MAX)
            previous = solution
            forces.append(solution.forces)
            errors.append(solution.load_error)
            iterations.append(solution.iterations)
        forces, errors = np.array(forces), np.array(errors)
        assert np.max(np.abs(errors[0])) < 1e-3 and np.max(np.abs(errors[-1])) > 10.0
        maxima[intervals] = (np.max(np.abs(np.diff(forces, axis=0))),
                             np.max(np.abs(np.diff(errors, axis=0))))
        assert np.median(iterations) <= 4
    # No jumps: the largest sample-to-sample change shrinks with the sampling interval.
    assert maxima[800][0] < 0.35 * maxima[200][0]
    assert maxima[800][1] < 0.35 * maxima[200][1]


def test_slacked_sensitivities_match_finite_differences():
    allocator = slacked([1.0, 1.0, 0.5], tolerance=1e-12, slack_smoothing=1e-2)
    solution = allocator.solve(W, INFEASIBLE)
    sensitivities = allocation_sensitivities(allocator, solution, W)
    step = 1e-5
    for j in range(3):
        e = np.zeros(3)
        e[j] = step
        numeric = ((allocator.solve(W, INFEASIBLE + e).forces
                    - allocator.solve(W, INFEASIBLE - e).forces) / (2 * step))
        np.testing.assert_allclose(sensitivities.wrench[:, j], numeric, atol=1e-5)


def test_bad_slack_weights_raise():
    with pytest.raises(ValueError, match="slack_weights must be > 0"):
        slacked([1.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="m = 3 rows"):
        slacked([1.0, 1.0]).solve(W, np.zeros(3))
