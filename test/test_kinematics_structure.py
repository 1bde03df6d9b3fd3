"""Cable kinematics: W(eta) of eq. 2.4, its pose derivatives (J-2 eqs. (A4)-(A5)) against
finite differences, and the drum tangent exit point of eq. 2.5 (both winding directions)."""
import math

import numpy as np
import pytest

from reathm_allocation.kinematics import (
    DrumTangentExits,
    KinematicsError,
    anchor_positions,
    cable_vectors,
    rotation_matrix,
    rotation_matrix_derivatives,
    structure_matrix,
    structure_matrix_derivatives,
    structure_matrix_with_derivatives,
    tangent_exit_point_jacobians,
    tangent_exit_points,
)

# J-2 Table 2 (a) anchors r^b and (d) uncrossed exit points p_a.
ANCHORS = np.array([[0.175, 0.95, 0.0], [0.175, -0.95, 0.0],
                    [-0.175, -0.95, 0.0], [-0.175, 0.95, 0.0]])
EXIT_POINTS = np.array([[3.25, 3.25, 0.0], [3.25, -3.25, 0.0],
                        [-3.25, -3.25, 0.0], [-3.25, 3.25, 0.0]])


def random_geometry(rng, count):
    exit_points = rng.uniform(-4.0, 4.0, (count, 3))
    anchors = rng.uniform(-0.5, 0.5, (count, 3))
    pose = np.concatenate([rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.5, 0.5, 3)])
    return pose, exit_points, anchors


def random_drums(rng, exit_points):
    count = exit_points.shape[0]
    return DrumTangentExits(exit_points, rng.uniform(0.02, 0.3, count), rng.random(count) < 0.5)


def numerical_pose_derivative(function, pose, step=1e-6):
    return np.stack([(function(pose + step * e) - function(pose - step * e)) / (2 * step)
                     for e in np.eye(6)])


def test_rotation_matrix_is_zyx_and_orthonormal():
    roll, pitch, yaw = 0.3, -0.2, 1.1
    rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    ry = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0],
                   [-np.sin(pitch), 0, np.cos(pitch)]])
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    rotation = rotation_matrix(roll, pitch, yaw)
    np.testing.assert_allclose(rotation, rz @ ry @ rx, atol=1e-15)
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-14)


def test_rotation_matrix_derivatives_match_finite_differences():
    angles = np.array([0.4, -0.7, 2.0])
    analytic = rotation_matrix_derivatives(*angles)
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1e-6
        numeric = (rotation_matrix(*(angles + e)) - rotation_matrix(*(angles - e))) / 2e-6
        np.testing.assert_allclose(analytic[k], numeric, atol=1e-9)


def test_structure_matrix_columns_are_unit_force_and_moment_about_platform_origin():
    rng = np.random.default_rng(1)
    pose, exit_points, anchors = random_geometry(rng, 6)
    W = structure_matrix(pose, exit_points, anchors)
    unit_vectors, lengths, lever_arms = cable_vectors(pose, exit_points, anchors)
    np.testing.assert_allclose(np.linalg.norm(W[:3], axis=0), 1.0)
    anchor_points = pose[:3] + lever_arms
    np.testing.assert_allclose(lengths, np.linalg.norm(exit_points - anchor_points, axis=1))
    # Moment of a unit pull at the anchor, about O^b: (p_e - p) x u.
    np.testing.assert_allclose(W[3:], np.cross(anchor_points - pose[:3], unit_vectors).T,
                               atol=1e-14)
    subset = structure_matrix(pose, exit_points, anchors, [0, 1, 5])
    np.testing.assert_array_equal(subset, W[[0, 1, 5]])


def test_structure_matrix_j2_platform_configuration_1_is_symmetric():
    W = structure_matrix(np.zeros(6), EXIT_POINTS, ANCHORS, [0, 1, 5])
    direction = np.array([3.075, 2.3]) / np.hypot(3.075, 2.3)
    np.testing.assert_allclose(W[0], direction[0] * np.array([1, 1, -1, -1]), atol=1e-14)
    np.testing.assert_allclose(W[1], direction[1] * np.array([1, -1, -1, 1]), atol=1e-14)
    np.testing.assert_allclose(W @ np.ones(4), 0.0, atol=1e-14)


@pytest.mark.parametrize("drums", [False, True], ids=["fixed_exit", "drum_tangent_exit"])
@pytest.mark.parametrize("seed", range(4))
def test_structure_matrix_derivatives_match_finite_differences(seed, drums):
    rng = np.random.default_rng(seed)
    pose, exit_points, anchors = random_geometry(rng, 7)
    exits = random_drums(rng, exit_points) if drums else exit_points
    W, derivatives = structure_matrix_with_derivatives(pose, exits, anchors)
    np.testing.assert_allclose(W, structure_matrix(pose, exits, anchors))
    numeric = numerical_pose_derivative(lambda p: structure_matrix(p, exits, anchors), pose)
    assert derivatives.shape == (6, 6, 7)
    np.testing.assert_allclose(derivatives, numeric, atol=2e-8)


def test_structure_matrix_derivatives_for_subsets_of_dofs():
    rng = np.random.default_rng(11)
    pose, exit_points, anchors = random_geometry(rng, 5)
    full = structure_matrix_derivatives(pose, exit_points, anchors)
    rows = [0, 1, 5]
    np.testing.assert_allclose(structure_matrix_derivatives(pose, exit_points, anchors, rows),
                               full[np.ix_(rows, rows)])
    np.testing.assert_allclose(structure_matrix_derivatives(pose, exit_points, anchors, rows,
                                                            range(6)),
                               full[:, rows, :])


def test_drum_tangent_exit_point_is_on_the_drum_and_tangent_to_the_cable():
    rng = np.random.default_rng(3)
    pose, exit_points, anchors = random_geometry(rng, 8)
    drums = random_drums(rng, exit_points)
    exits = tangent_exit_points(pose, anchors, drums)
    anchor_points, _ = anchor_positions(pose, anchors)
    radial = (exits - drums.centres)[:, :2]
    cable = (anchor_points - exits)[:, :2]
    np.testing.assert_allclose(np.linalg.norm(radial, axis=1), drums.radii, atol=1e-14)
    np.testing.assert_allclose(np.einsum("ij,ij->i", radial, cable), 0.0, atol=1e-13)
    np.testing.assert_allclose(exits[:, 2], drums.centres[:, 2])


def test_drum_winding_direction_selects_the_side_of_eq_2_5():
    # Drum at the origin, anchor straight along +x: d = 1, r = 0.6, l = 0.8.
    anchors = np.array([[1.0, 0.0, 0.0]])
    centre = np.zeros((1, 3))
    counterclockwise = tangent_exit_points(np.zeros(6), anchors,
                                           DrumTangentExits(centre, 0.6, False))
    clockwise = tangent_exit_points(np.zeros(6), anchors, DrumTangentExits(centre, 0.6, True))
    # eq. 2.5b: dx_a = r^2 dx / d^2 = 0.36, dy_a = +/- dx r l / d^2 = +/- 0.48.
    np.testing.assert_allclose(counterclockwise[0], [0.36, 0.48, 0.0], atol=1e-15)
    np.testing.assert_allclose(clockwise[0], [0.36, -0.48, 0.0], atol=1e-15)


def test_drum_with_zero_radius_is_a_fixed_exit_point():
    rng = np.random.default_rng(5)
    pose, exit_points, anchors = random_geometry(rng, 4)
    drums = DrumTangentExits(exit_points, 0.0, True)
    np.testing.assert_allclose(tangent_exit_points(pose, anchors, drums), exit_points)
    np.testing.assert_array_equal(tangent_exit_point_jacobians(pose, anchors, drums), 0.0)
    np.testing.assert_allclose(structure_matrix_derivatives(pose, drums, anchors),
                               structure_matrix_derivatives(pose, exit_points, anchors),
                               atol=1e-15)


def test_tangent_exit_point_jacobian_matches_finite_differences():
    rng = np.random.default_rng(7)
    pose, exit_points, anchors = random_geometry(rng, 6)
    drums = random_drums(rng, exit_points)
    jacobians = tangent_exit_point_jacobians(pose, anchors, drums)
    numeric = numerical_pose_derivative(lambda p: tangent_exit_points(p, anchors, drums), pose)
    # Translating the platform moves every anchor by the same vector.
    np.testing.assert_allclose(jacobians, numeric[:3].transpose(1, 2, 0), atol=1e-8)


def test_zero_cable_length_raises_naming_the_cable():
    exit_points = EXIT_POINTS.copy()
    exit_points[2] = ANCHORS[2]
    with pytest.raises(KinematicsError, match=r"cable\(s\) \[2\] have zero length"):
        structure_matrix(np.zeros(6), exit_points, ANCHORS)
    with pytest.raises(ValueError):
        structure_matrix_with_derivatives(np.zeros(6), exit_points, ANCHORS)


@pytest.mark.parametrize("pose, exit_points, anchors, message", [
    (np.zeros(5), EXIT_POINTS, ANCHORS, "pose must be"),
    (np.array([0, 0, np.nan, 0, 0, 0]), EXIT_POINTS, ANCHORS, "pose must be finite"),
    (np.zeros(6), EXIT_POINTS[:3], ANCHORS, "exit_points has 3 rows"),
    (np.zeros(6), EXIT_POINTS, ANCHORS[:, :2], r"anchors must have shape \(n, 3\)"),
    (np.zeros(6), np.where(EXIT_POINTS == 3.25, np.inf, EXIT_POINTS), ANCHORS,
     "exit_points must be finite"),
])
def test_bad_kinematic_input_raises_naming_the_argument(pose, exit_points, anchors, message):
    with pytest.raises(KinematicsError, match=message):
        structure_matrix(pose, exit_points, anchors)


def test_bad_dof_selection_and_anchor_inside_drum_raise():
    with pytest.raises(KinematicsError, match="controlled_dofs"):
        structure_matrix(np.zeros(6), EXIT_POINTS, ANCHORS, [0, 6])
    with pytest.raises(KinematicsError, match="pose_dofs"):
        structure_matrix_derivatives(np.zeros(6), EXIT_POINTS, ANCHORS, [0, 1], [1, 1])
    drums = DrumTangentExits(EXIT_POINTS, 5.0, True)
    with pytest.raises(KinematicsError, match="inside the drum circle"):
        tangent_exit_points(np.zeros(6), ANCHORS, drums)
    with pytest.raises(KinematicsError, match="drum radii"):
        DrumTangentExits(EXIT_POINTS, -0.1, True)


def test_the_rig_evaluator_gives_structure_matrix_at_every_pose():
    """StructureMatrix (the allocation node's hot path) against structure_matrix: fixed exits
    over random poses and DOF selections, drum exits, and the same refusals."""
    from reathm_allocation.kinematics import StructureMatrix
    rng = np.random.default_rng(1218)
    exits = rng.uniform(-3.0, 3.0, (8, 3))
    anchors = rng.uniform(-0.5, 0.5, (8, 3))
    for dofs in (None, [0, 1, 5], [5, 0], list(range(6))):
        evaluate = StructureMatrix(exits, anchors, dofs)
        for _ in range(50):
            pose = np.concatenate([rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.4, 0.4, 3)])
            np.testing.assert_allclose(evaluate(pose), structure_matrix(pose, exits, anchors,
                                                                        dofs),
                                       rtol=0, atol=1e-14)
    drums = DrumTangentExits(centres=exits[:4], radii=np.full(4, 0.05),
                             clockwise=np.array([True, False, True, False]))
    pose = np.array([0.1, -0.05, 0.0, 0.0, 0.0, 0.2])
    np.testing.assert_array_equal(StructureMatrix(drums, anchors[:4], [0, 1, 5])(pose),
                                  structure_matrix(pose, drums, anchors[:4], [0, 1, 5]))
    evaluate = StructureMatrix(exits[:1], np.zeros((1, 3)))
    with pytest.raises(KinematicsError, match="zero length"):
        evaluate(np.concatenate([exits[0], np.zeros(3)]))
    with pytest.raises(KinematicsError, match="finite"):
        evaluate([math.nan, 0, 0, 0, 0, 0])
    with pytest.raises(KinematicsError, match="exit_points"):
        StructureMatrix(exits[:3], anchors)
