"""J-2 Table 3 reproduced: f'* (the solution at w_ref = 0), its three sensitivity blocks and the
cost column, for both platform configurations of J-2 Table 2.

Setup (J-2 section 4): actuator configuration 1 = anchors of Table 2 (a) with the uncrossed exit
points of Table 2 (d); controlled DOFs eta_3 = (x, y, yaw); cost (5) with c1 = c2 = 0.1,
alpha = 20, f_min = 1, f_max = 50, f_0 = 10.

Column headers of Table 3, as printed: "(grad_wref f'*)", "(grad_wref f'*)" (a typo: the second
block is grad_eta f'*, the motion sensitivity c_p2 of eq. (8)), "(grad_eta W) f'*" and
"g(f*) - g(f0)". The last column is *not* the difference: the printed -2.3784 / -1.9314 are
g(f'*) itself. At platform configuration 1, f'* = 11.4041 N on every cable and
g(f'*) = -2.37842 while g(f_0) = -2.35444, so g(f'*) - g(f_0) = -0.02398; the test below
asserts that, to make the reading explicit.
"""
import numpy as np
import pytest

from reathm_allocation.allocation import ForceAllocator, kkt_residual
from reathm_allocation.kinematics import structure_matrix_with_derivatives
from reathm_allocation.sensitivity import (
    allocation_sensitivities,
    force_sensitivity_to_pose,
    force_sensitivity_to_wrench,
    kinematic_sensitivity,
)

ANCHORS = np.array([[0.175, 0.95, 0.0], [0.175, -0.95, 0.0],
                    [-0.175, -0.95, 0.0], [-0.175, 0.95, 0.0]])
EXIT_POINTS = np.array([[3.25, 3.25, 0.0], [3.25, -3.25, 0.0],
                        [-3.25, -3.25, 0.0], [-3.25, 3.25, 0.0]])
CONTROLLED = [0, 1, 5]        # x, y, yaw

TABLE_3 = {
    "platform_configuration_1": dict(
        eta3=(0.0, 0.0, 0.0),
        wrench=[[0.31, 0.42, -0.38], [0.31, -0.42, 0.38],
                [-0.31, -0.42, -0.38], [-0.31, 0.42, 0.38]],
        pose=[[1.33, 3.18, -14.61], [1.33, -3.18, 14.61],
              [-1.33, -3.18, -14.61], [-1.33, 3.18, 14.61]],
        kinematic=[[-4.26, 0.0, 0.0], [0.0, -7.62, 0.0], [0.0, 0.0, -38.32]],
        cost=-2.3784),
    "platform_configuration_2": dict(
        eta3=(1.9, -0.7, -0.15),
        wrench=[[1.02, 0.39, -1.08], [0.89, -0.6, -0.51], [0.26, -0.36, -1.17], [-0.4, 0.1, 0.5]],
        pose=[[5.42, 1.44, -22.7], [3.4, -2.38, -4.26],
              [-1.08, -3.91, -31.05], [-3.31, 1.68, 22.24]],
        kinematic=[[-7.81, -1.2, -0.15], [-1.2, -5.29, -2.95], [-0.15, -2.95, -39.31]],
        cost=-1.9314),
}


def j2_allocator():
    return ForceAllocator(f_min=1.0, f_max=50.0, f_pref=10.0, alpha=20.0, c1=0.1, c2=0.1,
                          tolerance=1e-10)


def solve_platform_configuration(eta3):
    pose = np.array([eta3[0], eta3[1], 0.0, 0.0, 0.0, eta3[2]])
    W, derivatives = structure_matrix_with_derivatives(pose, EXIT_POINTS, ANCHORS, CONTROLLED)
    allocator = j2_allocator()
    solution = allocator.solve(W, np.zeros(3))
    return allocator, W, derivatives, solution


@pytest.mark.parametrize("name", sorted(TABLE_3))
def test_j2_table_3_is_reproduced(name):
    expected = TABLE_3[name]
    allocator, W, derivatives, solution = solve_platform_configuration(expected["eta3"])
    assert solution.converged and solution.feasible
    stationarity, primal = kkt_residual(allocator, W, np.zeros(3), solution)
    assert stationarity < 1e-9 and primal < 1e-12
    sensitivities = allocation_sensitivities(allocator, solution, W, derivatives)
    # Table 3 prints two decimals: agreement to rounding (half a unit in the last place).
    np.testing.assert_allclose(sensitivities.wrench, expected["wrench"], atol=0.005 + 1e-9)
    np.testing.assert_allclose(sensitivities.pose, expected["pose"], atol=0.005 + 1e-9)
    np.testing.assert_allclose(sensitivities.kinematic, expected["kinematic"], atol=0.005 + 1e-9)
    assert solution.cost == pytest.approx(expected["cost"], abs=5e-5)


def test_the_cost_column_is_g_of_f_star_not_the_difference():
    allocator, _, _, solution = solve_platform_configuration((0.0, 0.0, 0.0))
    np.testing.assert_allclose(solution.forces, 11.404124, atol=1e-6)
    preferred_cost = allocator.cable_cost(np.full(4, 10.0))
    assert preferred_cost == pytest.approx(-2.35444, abs=1e-5)
    assert solution.cost - preferred_cost == pytest.approx(-0.02398, abs=1e-5)


def test_separate_sensitivity_functions_agree_with_the_combined_one():
    allocator, W, derivatives, solution = solve_platform_configuration(
        TABLE_3["platform_configuration_2"]["eta3"])
    combined = allocation_sensitivities(allocator, solution, W, derivatives)
    np.testing.assert_allclose(force_sensitivity_to_wrench(allocator, solution, W),
                               combined.wrench)
    np.testing.assert_allclose(force_sensitivity_to_pose(allocator, solution, W, derivatives),
                               combined.pose)
    np.testing.assert_allclose(kinematic_sensitivity(solution, derivatives), combined.kinematic)
