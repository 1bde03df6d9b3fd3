"""Continuity (J-1's central claim): along a smooth pose / wrench trajectory the forces of the
barrier cost (5) are C^1 with bounded second derivative, while the clipped pseudoinverse (C-2)
and the 2-norm QP have kinks where a bound becomes active.

Measure: R(h) = max |f(t + h) - 2 f(t) + f(t - h)| / h^2. For a function with bounded second
derivative R(h) tends to max |f''| as h -> 0; at a kink with a jump J in f', R(h) >= J / (2h)
grows like 1/h. Refining the sampling four times therefore leaves R about unchanged for a C^1
solution and multiplies it by about four at a kink.
"""
import numpy as np
import pytest

from reathm_allocation.allocation import ForceAllocator
from reathm_allocation.baselines import QuadraticProgramAllocator, pseudoinverse_allocation
from reathm_allocation.kinematics import structure_matrix

ANCHORS = np.array([[0.175, 0.95, 0.0], [0.175, -0.95, 0.0],
                    [-0.175, -0.95, 0.0], [-0.175, 0.95, 0.0]])
EXIT_POINTS = np.array([[3.25, 3.25, 0.0], [3.25, -3.25, 0.0],
                        [-3.25, -3.25, 0.0], [-3.25, 3.25, 0.0]])
F_MIN, F_MAX, PRETENSION = 1.0, 50.0, 10.0


def trajectory(tau):
    """A smooth surge/sway/yaw excursion of J-2 platform configuration 1 with a smooth wrench
    that drives the unconstrained least-squares forces below f_min around tau = 0.5."""
    pose = np.array([0.6 * tau, 0.3 * np.sin(np.pi * tau), 0.0, 0.0, 0.0,
                     0.1 * np.sin(2 * np.pi * tau)])
    w_ref = np.array([20 * np.sin(np.pi * tau) + 4 * tau, 8 * np.cos(np.pi * tau), 2 * tau])
    return structure_matrix(pose, EXIT_POINTS, ANCHORS, [0, 1, 5]), w_ref


def second_difference_ratio(samples, step):
    return float(np.max(np.abs(samples[2:] - 2 * samples[1:-1] + samples[:-2])) / step ** 2)


@pytest.fixture(scope="module")
def sampled_forces():
    allocator = ForceAllocator(F_MIN, F_MAX, PRETENSION, 20.0, 0.1, 0.1, tolerance=1e-10)
    quadratic_program = QuadraticProgramAllocator(F_MIN, F_MAX, PRETENSION, tolerance=1e-10)
    results = {}
    for intervals in (150, 600):
        ours, clipped, qp, unclipped = [], [], [], []
        previous = None
        for tau in np.linspace(0.0, 1.0, intervals + 1):
            W, w_ref = trajectory(tau)
            solution = allocator.solve(W, w_ref, warm_start=previous)
            assert solution.converged and solution.feasible
            previous = solution
            ours.append(solution.forces)
            clipped.append(pseudoinverse_allocation(W, w_ref, PRETENSION, F_MIN, F_MAX))
            qp_solution = quadratic_program.solve(W, w_ref)
            assert qp_solution.feasible
            qp.append(qp_solution.forces)
            unclipped.append(PRETENSION + np.linalg.pinv(W) @ (w_ref - W @ np.full(4, PRETENSION)))
        results[intervals] = {name: np.array(values) for name, values in
                              dict(ours=ours, clipped=clipped, qp=qp, unclipped=unclipped).items()}
    return results


def test_the_trajectory_activates_the_bounds_of_the_baselines(sampled_forces):
    samples = sampled_forces[600]
    assert samples["unclipped"].min() < F_MIN - 0.5          # the pseudoinverse leaves the bounds
    assert np.isclose(samples["qp"].min(), F_MIN, atol=1e-6)  # the QP sits on f_min for a while
    assert samples["ours"].min() > F_MIN                      # the barrier keeps ours inside


def test_barrier_allocation_is_c1_and_the_baselines_are_not(sampled_forces):
    coarse, fine = sampled_forces[150], sampled_forces[600]
    ratios = {name: (second_difference_ratio(coarse[name], 1 / 150),
                     second_difference_ratio(fine[name], 1 / 600))
              for name in ("ours", "clipped", "qp")}
    ours_coarse, ours_fine = ratios["ours"]
    assert ours_fine < 1.1 * ours_coarse                       # converges: bounded f''
    for name in ("clipped", "qp"):
        baseline_coarse, baseline_fine = ratios[name]
        assert baseline_fine > 3.0 * baseline_coarse, name    # grows like 1/h: a kink
        assert baseline_fine > 20.0 * ours_fine, name


def test_forces_and_first_differences_are_continuous(sampled_forces):
    fine = sampled_forces[600]["ours"]
    first = np.diff(fine, axis=0) * 600
    # Bounded first derivative and bounded change of it between samples (C^1).
    assert np.max(np.abs(first)) < 200.0
    assert np.max(np.abs(np.diff(first, axis=0))) < 1.0
