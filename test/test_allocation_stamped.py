"""w_ref allocated with the pose of its own stamp (reathm_allocation.stamped), the core of the
force_allocation node and of the in-process loop."""
import math

import numpy as np
import pytest

from reathm_allocation.config import allocator_from_params
from reathm_allocation.kinematics import structure_matrix
from reathm_allocation.stamped import POSE_MEMORY, RejectedInput, StampedAllocator
from reathm_common.params import load_parameter_files
from reathm_common.rig import rig_from_params


@pytest.fixture(scope="module")
def params():
    from conftest import REPO
    return load_parameter_files([REPO / "config/rigs/barge_configuration_2.yaml",
                                 REPO / "config/experiments/barge_surge_decay.yaml"])


def make(params):
    rig = rig_from_params(params)
    return StampedAllocator(allocator_from_params(params, rig), rig), rig


def pose(x, yaw=0.0):
    return np.array([x, 0.0, 0.0, 0.0, 0.0, yaw])


def wrench(fx):
    return np.array([fx, 0.0, 0.0, 0.0, 0.0, 0.0])


def test_w_is_built_from_the_pose_of_the_same_stamp(params):
    stamped, rig = make(params)
    stamped.push_pose(1, pose(0.3, 0.1))
    stamped.push_pose(2, pose(-0.3, -0.1))
    result = stamped.allocate(1, wrench(-2.0))
    assert result.matched_pose
    dofs = list(rig.controlled_dofs)
    direct = allocator_from_params(params, rig).solve(
        structure_matrix(pose(0.3, 0.1), rig.exit_points, rig.anchors, dofs), wrench(-2.0)[dofs])
    np.testing.assert_allclose(result.solution.forces, direct.forces, atol=1e-6)
    np.testing.assert_array_equal(result.reference, wrench(-2.0)[dofs])
    # and they differ from the latest pose's: the match matters
    latest = allocator_from_params(params, rig).solve(
        structure_matrix(pose(-0.3, -0.1), rig.exit_points, rig.anchors, dofs), wrench(-2.0)[dofs])
    assert np.max(np.abs(latest.forces - direct.forces)) > 1e-3


def test_an_unknown_stamp_takes_the_latest_pose_and_old_poses_are_forgotten(params):
    stamped, rig = make(params)
    for k in range(POSE_MEMORY + 1):
        stamped.push_pose(k, pose(0.001 * k))
    assert not stamped.allocate(0, wrench(-1.0)).matched_pose       # forgotten
    assert stamped.allocate(1, wrench(-1.0)).matched_pose
    unknown = stamped.allocate(10_000, wrench(-1.0))
    assert not unknown.matched_pose
    dofs = list(rig.controlled_dofs)
    direct = allocator_from_params(params, rig).solve(
        structure_matrix(pose(0.001 * POSE_MEMORY), rig.exit_points, rig.anchors, dofs),
        wrench(-1.0)[dofs])
    np.testing.assert_allclose(unknown.solution.forces, direct.forces, atol=1e-6)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_input_is_rejected_and_changes_nothing(params, bad):
    stamped, rig = make(params)
    with pytest.raises(RejectedInput, match="w_ref before any pose"):
        stamped.allocate(1, wrench(1.0))
    with pytest.raises(RejectedInput, match="non-finite pose"):
        stamped.push_pose(1, pose(bad))
    assert not stamped.has_pose
    stamped.push_pose(2, pose(0.1))
    with pytest.raises(RejectedInput, match="non-finite w_ref"):
        stamped.allocate(2, wrench(bad))
    with pytest.raises(RejectedInput, match="6 components"):
        stamped.allocate(2, [1.0, 2.0])
    uncontrolled = [dof for dof in range(6) if dof not in rig.controlled_dofs]
    if uncontrolled:   # a component the rig does not control is not read
        ignored = wrench(-1.0)
        ignored[uncontrolled[0]] = bad
        assert stamped.allocate(2, ignored).solution.converged


def test_each_solve_is_warm_started_from_the_last_converged_one(params):
    stamped, _ = make(params)
    stamped.push_pose(1, pose(0.2, 0.05))
    first = stamped.allocate(1, wrench(-3.0)).solution
    again = stamped.allocate(1, wrench(-3.0)).solution
    assert first.converged and again.converged
    assert again.iterations < first.iterations
