"""Cable collision, J-2 Algorithm 1: segment distances (against dense sampling), cable to cable
with the crossing z offset of eq. (12), cable to the platform hull."""
from pathlib import Path

import numpy as np
import pytest

from reathm_allocation.placement.collision import check_collisions, segment_distances
from reathm_allocation.placement.spec import load_problem

J2 = Path(__file__).resolve().parents[1] / "config/placement/j2_barge.yaml"


@pytest.fixture(scope="module")
def problem():
    return load_problem(J2)


def sampled_distance(p0, p1, q0, q1, count=401):
    s = np.linspace(0.0, 1.0, count)
    first = p0 + s[:, None] * (p1 - p0)
    second = q0 + s[:, None] * (q1 - q0)
    return np.min(np.linalg.norm(first[:, None, :] - second[None, :, :], axis=2))


def test_segment_distances_match_dense_sampling():
    rng = np.random.default_rng(5)
    points = rng.uniform(-1.0, 1.0, size=(30, 4, 3))
    exact = segment_distances(points[:, 0], points[:, 1], points[:, 2], points[:, 3])
    for row, value in zip(points, exact):
        sampled = sampled_distance(*row)
        assert value <= sampled + 1e-12
        assert sampled - value < 1e-2       # sampling resolution: 1/400 of a segment


def test_segment_distance_special_cases():
    origin = np.zeros(3)
    ex, ey, ez = np.eye(3)
    assert segment_distances(origin, ex, ez, ez + ex) == pytest.approx(1.0)      # parallel
    assert segment_distances(origin, ex, 2 * ex, 3 * ex) == pytest.approx(1.0)   # collinear, apart
    assert segment_distances(-ex, ex, -ey + 0.3 * ez,
                             ey + 0.3 * ez) == pytest.approx(0.3)                # crossing over
    assert segment_distances(origin, origin, ey, ey + ex) == pytest.approx(1.0)  # a point
    assert segment_distances(ez, ez, ey, ey) == pytest.approx(np.sqrt(2.0))      # two points


def test_crossed_cables_pass_with_the_z_offset_of_eq_12(problem):
    crossed = problem.reference("actuator_configuration_2").exit_points
    check = check_collisions(problem, crossed, np.zeros((1, 3)))
    # Cables 1 and 2 cross at y = 0, 0.95 / 4.2 of the way from the anchors: the 2 x 2.5 cm
    # offset at the exit points leaves 2 * 0.025 * 0.95 / 4.2 = 1.13 cm there (the segments are
    # not horizontal, so the closest distance is a little less).
    assert 0.010 < check.cable_distances[0, 0, 1] < 0.0114
    assert not check.collides[0]
    flat = crossed.copy()
    flat[:, 2] = 0.0
    assert check_collisions(problem, flat, np.zeros((1, 3))).collides[0]


def test_shared_exit_point_is_a_collision(problem):
    # l_pa = 0: cables 1 and 4 leave from the same point (0, 3.25).
    check = check_collisions(problem, problem.placement.exit_points(0.0), np.zeros((1, 3)))
    assert check.collides[0]
    assert check.cable_distances[0, 0, 3] == pytest.approx(0.0, abs=1e-12)
    assert "cables 1 and 4" in check.describe(0)


def test_a_cable_running_across_the_platform_collides_with_the_hull(problem):
    # l_pa = 22.5: cable 1 (anchor (0.175, 0.95)) and cable 4 go to (0, -3.25), across the deck.
    check = check_collisions(problem, problem.placement.exit_points(22.5), np.zeros((1, 3)))
    assert check.hull_distances[0, 0] == 0.0 and check.hull_distances[0, 3] == 0.0
    assert check.collides[0]
    # The Table 2 configurations leave their anchors outwards: clear of the hull.
    for name in ("actuator_configuration_1", "actuator_configuration_2"):
        assert np.all(check_collisions(problem, problem.reference(name).exit_points,
                                       np.zeros((1, 3))).hull_distances > 0.1)


def test_rotation_moves_the_cables(problem):
    uncrossed = problem.reference("actuator_configuration_1").exit_points
    poses = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, np.radians(40.0)], [0.0, 0.0, np.pi]])
    check = check_collisions(problem, uncrossed, poses)
    assert not check.collides[0] and not check.collides[1]
    # Turned half round, every cable leaves its anchor across the deck (into the hull).
    np.testing.assert_array_equal(check.hull_distances[2], 0.0)
    assert check.collides[2] and "platform hull" in check.describe(2)
