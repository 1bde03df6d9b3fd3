"""The placement problem specification (J-2 Procedure 1 step 1) and the J-2 section 4 file:
walls and protrusion give Lambda_1..3 of eq. (11), l_pa follows eq. (13), the exit points
eq. (9) with the crossing offset of eq. (12); bad input names the key."""
import math

import numpy as np
import pytest

from reathm_common.params import load_parameter_file
from reathm_allocation.placement.spec import PlacementSpecError, load_problem, problem_from_params

J2 = "config/placement/j2_barge.yaml"


def j2_params(repo, **overrides):
    params = load_parameter_file(repo / J2)
    params.update({f"placement_problem.{key}": value for key, value in overrides.items()})
    return params


@pytest.fixture
def problem(repo):
    return load_problem(repo / J2)


def test_walls_moved_by_the_protrusion_are_the_exit_lines_of_eq_11(problem):
    np.testing.assert_allclose(problem.placement.exit_lines,
                               [[[0.0, 3.25], [8.0, 3.25]], [[8.0, 3.25], [8.0, -3.25]],
                                [[8.0, -3.25], [0.0, -3.25]]],
                               atol=1e-12)
    assert problem.placement.total_length == pytest.approx(22.5)


@pytest.mark.parametrize("l_pa, x_act, y_act", [
    (0.0, 0.0, 3.25), (4.86, 4.86, 3.25), (8.0, 8.0, 3.25), (11.25, 8.0, 0.0),
    (14.47, 8.0, -3.22), (15.72, 6.78, -3.25), (22.5, 0.0, -3.25)])
def test_placement_parameter_follows_eq_13(problem, l_pa, x_act, y_act):
    np.testing.assert_allclose(problem.placement.lead_exit(l_pa), [x_act, y_act], atol=1e-12)
    assert problem.placement.parameter_of([x_act, y_act]) == pytest.approx(l_pa, abs=1e-12)


def test_exit_points_of_eq_9_reproduce_table_2_d_and_e(problem):
    placement = problem.placement
    uncrossed = placement.exit_points(3.25)                    # (3.25, 3.25) on Lambda_1
    crossed = placement.exit_points(22.5 - 3.25)               # (3.25, -3.25) on Lambda_3
    np.testing.assert_allclose(uncrossed,
                               problem.reference("actuator_configuration_1").exit_points,
                               atol=1e-12)
    np.testing.assert_allclose(crossed, problem.reference("actuator_configuration_2").exit_points,
                               atol=1e-12)
    assert not placement.is_crossed(3.25) and placement.is_crossed(19.25)
    # Eq. (12): z_c = 0.025 iff y_act <= 0, i.e. l_pa >= 11.25.
    assert not placement.is_crossed(11.24) and placement.is_crossed(11.25)


def test_workspace_cells_lie_in_eq_14_and_are_equal_cells(problem):
    workspace = problem.workspace
    cells = workspace.cells()
    x, y, yaw = cells.T
    assert np.all(x ** 2 + 2 * y ** 2 < 3.0)
    limit = np.radians(20.0 - 10.0 * (x ** 2 + 2 * y ** 2) / 3.0)
    assert np.all(np.abs(yaw) <= limit + 1e-12)
    # Equal cells on one lattice: every coordinate is a multiple of its spacing.
    np.testing.assert_allclose(x / 0.2, np.round(x / 0.2), atol=1e-9)
    np.testing.assert_allclose(yaw / math.radians(4.0), np.round(yaw / math.radians(4.0)),
                               atol=1e-9)
    assert len(np.unique(cells.round(9), axis=0)) == len(cells)
    # Serpentine order: consecutive cells are neighbours (warm starts).
    steps = np.abs(np.diff(cells, axis=0))
    assert np.all((steps[:, 0] < 0.2 + 1e-9) & (steps[:, 1] <= 2 * 1.23 + 1e-9))
    assert workspace.contains(workspace.boundary_poses()).all()


def test_prioritisations_are_eq_17(problem):
    for weights, (kx, ky) in zip(problem.prioritisations, [(1, 1), (4, 1), (1, 4)]):
        assert weights.kappa_g == 10.0
        np.testing.assert_allclose(weights.kappa_1, 5 * np.array([kx, ky, 0.5]))
        np.testing.assert_allclose(weights.kappa_2, [kx, ky, 0.1])
        np.testing.assert_allclose(weights.kappa_3, 0.2 * np.array([kx, ky, 0.1]))


@pytest.mark.parametrize("overrides, key", [
    ({"prioritisation_2.kappa_1": [20.0, -5.0, 2.5]},
     "placement_problem.prioritisation_2.kappa_1"),
    ({"prioritisation_1.kappa_g": -1.0}, "placement_problem.prioritisation_1.kappa_g"),
    ({"workspace.bound": 0.0}, "placement_problem.workspace.bound"),
    ({"workspace.yaw_upper_deg": [-30.0, 0.0]}, "placement_problem.workspace.yaw_upper_deg"),
    ({"workspace.quadratic": [1.0, -2.0]}, "placement_problem.workspace.quadratic"),
    ({"placement.protrusion": 9.0}, "placement_problem.placement.protrusion"),
    ({"placement.lambda_2.end": [8.1, 3.35]}, "placement_problem.placement.lambda_2"),
    ({"collision.hull_x": [0.3, -0.3, -0.3, 0.3], "collision.hull_y": [1.2, 1.2, -1.2, -1.2]},
     "placement_problem.collision.hull_x"),            # anchors strictly inside the hull
    ({"collision.hull_x": [0.175, -0.175, 0.175, -0.175]},
     "placement_problem.collision.hull_x"),            # not convex
    ({"cost.preferred_force": 60.0}, "placement_problem.cost.preferred_force"),
    ({"controlled_dofs": ["x", "z"]}, "placement_problem.controlled_dofs"),
    ({"wrench_requirement.pose_gain": [1.0, 2.0]},
     "placement_problem.wrench_requirement.pose_gain"),
    ({"search.parameter_step": 0.0}, "placement_problem.search.parameter_step"),
])
def test_bad_specifications_name_the_key(repo, overrides, key):
    with pytest.raises(PlacementSpecError) as caught:
        problem_from_params(j2_params(repo, **overrides))
    assert caught.value.key == key
    assert isinstance(caught.value, ValueError)


def test_a_degenerate_workspace_grid_is_rejected(repo):
    # yaw allowed only in (0.5, 1) deg and a 4 deg yaw lattice: no cell centre in N_req.
    params = j2_params(repo, **{"workspace.yaw_lower_deg": [0.5, 0.0],
                                "workspace.yaw_upper_deg": [1.0, 0.0]})
    with pytest.raises(PlacementSpecError, match="holds no cell"):
        problem_from_params(params)


def test_mixed_type_arrays_are_rejected_like_ros(repo, tmp_path):
    text = (repo / J2).read_text().replace("mirror_x: [1.0, 1.0, -1.0, -1.0]",
                                           "mirror_x: [1.0, 1, -1.0, -1.0]")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match="mirror_x"):
        load_problem(path)
