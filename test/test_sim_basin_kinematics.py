"""The simulator's written-out planar cable geometry equals the allocation kinematics (eq. 2.4)."""
import numpy as np

from reathm_allocation.kinematics import cable_vectors
from reathm_common.params import load_parameter_files
from reathm_common.rig import rig_from_params
from reathm_sim.basin import BasinSimulation
from reathm_sim.config import basin_config_from_params


def test_planar_hot_path_matches_cable_vectors(repo):
    params = load_parameter_files([repo / "config/rigs/barge_configuration_2.yaml",
                                   repo / "config/experiments/barge_surge_decay.yaml"])
    rig = rig_from_params(params)
    sim = BasinSimulation(basin_config_from_params(params), rig)
    rng = np.random.default_rng(4)
    for _ in range(20):
        x, y, yaw = rng.uniform([-1.0, -0.8, -0.4], [1.0, 0.8, 0.4])
        u, v, r = rng.normal(0.0, 0.2, 3)
        unit_x, unit_y, lengths, lever_x, lever_y, rates = np.array(sim._cable_kinematics(
            np.array([x, y, yaw, u, v, r]))).T
        pose = np.array([x, y, 0.0, 0.0, 0.0, yaw])
        units, expected_lengths, levers = cable_vectors(pose, rig.exit_points, rig.anchors)
        np.testing.assert_allclose(unit_x, units[:, 0], atol=1e-12)
        np.testing.assert_allclose(unit_y, units[:, 1], atol=1e-12)
        np.testing.assert_allclose(lengths, expected_lengths, atol=1e-12)
        np.testing.assert_allclose(np.c_[lever_x, lever_y], levers[:, :2], atol=1e-12)
        # length rate: finite difference of the length along the motion
        step = 1e-6
        c, s = np.cos(yaw), np.sin(yaw)
        moved = pose + step * np.array([c * u - s * v, s * u + c * v, 0.0, 0.0, 0.0, r])
        _, moved_lengths, _ = cable_vectors(moved, rig.exit_points, rig.anchors)
        np.testing.assert_allclose(rates, (moved_lengths - expected_lengths) / step, atol=1e-5)
