"""allocator_from_params: ForceAllocator from flat allocation.* parameters and the rig bounds."""
import numpy as np
import pytest

from reathm_allocation.allocation import ForceAllocator
from reathm_allocation.config import allocator_from_params
from reathm_allocation.kinematics import structure_matrix
from reathm_common.params import ParameterError
from reathm_common.rig import rig_from_params

EXIT_POINTS = [[3.25, 3.25, 0.0], [3.25, -3.25, 0.0], [-3.25, -3.25, 0.0], [-3.25, 3.25, 0.0]]
ANCHORS = [[0.175, 0.95, 0.0], [0.175, -0.95, 0.0], [-0.175, -0.95, 0.0], [-0.175, 0.95, 0.0]]


def parameters(**overrides):
    params = {
        "rig.name": "j2_actuator_configuration_1",
        "rig.cable_names": ["winch_1", "winch_2", "winch_3", "winch_4"],
        "rig.controlled_dofs": ["x", "y", "yaw"],
        "rig.force_min": 1.0,
        "rig.force_max": [50.0, 50.0, 45.0, 50.0],
        "rig.safe_pretension": 10.0,
        "allocation.preferred_force": 10.0,
        "allocation.alpha": 20.0,
        "allocation.c1": 0.1,
        "allocation.c2": 0.1,
    }
    for index, (exit_point, anchor) in enumerate(zip(EXIT_POINTS, ANCHORS), start=1):
        params.update({
            f"rig.winch_{index}.exit_point": exit_point,
            f"rig.winch_{index}.anchor": anchor,
            f"rig.winch_{index}.drum_radius": 0.06,
            f"rig.winch_{index}.spring_stiffness": 8.0,
        })
    params.update(overrides)
    return {key: value for key, value in params.items() if value is not None}


def test_standard_allocator_takes_bounds_from_the_rig():
    params = parameters()
    allocator = allocator_from_params(params)
    assert isinstance(allocator, ForceAllocator) and not allocator.slacked
    assert allocator.cable_count == 4
    cables = allocator.cable_parameters(4)
    np.testing.assert_array_equal(cables.force_min, 1.0)
    np.testing.assert_array_equal(cables.force_max, [50.0, 50.0, 45.0, 50.0])
    np.testing.assert_allclose(cables.quadratic, 2.0 / 20.0 ** 2)
    rig = rig_from_params(params)
    W = structure_matrix(np.zeros(6), rig.exit_points, rig.anchors, rig.controlled_dofs)
    solution = allocator.solve(W, np.zeros(3))
    assert solution.converged and np.all(solution.forces < rig.force_max)
    assert allocator_from_params(params, rig).cable_count == 4


def test_slacked_allocator_and_optional_keys():
    allocator = allocator_from_params(parameters(**{
        "allocation.slack.enabled": True, "allocation.slack.weights": [1.0, 1.0, 0.1],
        "allocation.slack.smoothing": 1e-4, "allocation.max_iterations": 20,
        "allocation.alpha": [20.0, 20.0, 25.0, 20.0]}))
    assert (allocator.slacked and allocator.max_iterations == 20
            and allocator.slack_smoothing == 1e-4)
    np.testing.assert_array_equal(allocator.slack_weights(3), [1.0, 1.0, 0.1])
    np.testing.assert_allclose(allocator.cable_parameters(4).quadratic[2], 2.0 / 25.0 ** 2)


@pytest.mark.parametrize("overrides, key", [
    ({"allocation.alpha": None}, "allocation.alpha"),
    ({"allocation.c1": -0.1}, "allocation.c1"),
    ({"allocation.c2": "x"}, "allocation.c2"),
    ({"allocation.preferred_force": 60.0}, "allocation.preferred_force"),
    ({"allocation.preferred_force": [10.0, 10.0]}, "allocation.preferred_force"),
    ({"allocation.slack.enabled": True}, "allocation.slack.weights"),
    ({"allocation.slack.enabled": True, "allocation.slack.weights": [1.0, 1.0]},
     "allocation.slack.weights"),
    ({"allocation.slack.enabled": True, "allocation.slack.weights": [1.0, 0.0, 1.0]},
     "allocation.slack.weights"),
    ({"allocation.slack.enabled": "yes"}, "allocation.slack.enabled"),
    ({"allocation.max_iterations": 0}, "allocation.max_iterations"),
    ({"allocation.tolerance": 0.0}, "allocation.tolerance"),
])
def test_bad_parameters_name_the_key(overrides, key):
    with pytest.raises(ParameterError) as error:
        allocator_from_params(parameters(**overrides))
    assert error.value.key == key
