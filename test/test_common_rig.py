"""reathm_common.rig: the rig file validates at start-up and names the offending key."""
import numpy as np
import pytest

from reathm_common.params import ParameterError, load_parameter_file
from reathm_common.rig import rig_from_params


@pytest.fixture
def barge(repo):
    return load_parameter_file(repo / "config/rigs/barge_configuration_2.yaml")


def test_barge_rig_is_table_2_3_configuration_2(barge):
    rig = rig_from_params(barge)
    assert rig.cable_names == ("winch_1", "winch_2", "winch_3", "winch_4")
    assert rig.controlled_dofs == (0, 1, 5)
    np.testing.assert_allclose(rig.exit_points[:, :2],
                               [[4.07, 3.05], [4.07, -3.18], [-4.07, 3.18], [-4.07, -3.05]])
    np.testing.assert_allclose(rig.anchors[:, :2],
                               [[0.18, 0.95], [0.18, -0.95], [-0.18, 0.95], [-0.18, -0.95]])
    assert rig.force_min.tolist() == [1.0] * 4 and rig.force_max.tolist() == [50.0] * 4


@pytest.mark.parametrize("key, value, named", [
    ("rig.winch_2.exit_point", [4.07, 3.05], "rig.winch_2.exit_point"),
    ("rig.force_max", 0.5, "rig.force_max"),
    ("rig.force_max", [50.0, 50.0, 50.0], "rig.force_max"),
    ("rig.force_min", "1.0", "rig.force_min"),
    ("rig.controlled_dofs", ["x", "sway"], "rig.controlled_dofs"),
    ("rig.cable_names", ["winch_1", "winch_2", "winch_3"], "rig.cable_names"),
    ("rig.winch_1.spring_stiffness", -8.0, "rig.winch_1.spring_stiffness"),
    ("rig.safe_pretension", 60.0, "rig.safe_pretension"),
    ("rig.winch_4.drum_radius", 0.0, "rig.winch_4.drum_radius"),
])
def test_bad_values_name_their_key(barge, key, value, named):
    params = dict(barge, **{key: value})
    with pytest.raises(ParameterError) as error:
        rig_from_params(params)
    assert error.value.key == named


def test_missing_key_is_named(barge):
    params = {key: value for key, value in barge.items() if key != "rig.winch_3.anchor"}
    with pytest.raises(ParameterError, match="rig.winch_3.anchor"):
        rig_from_params(params)


def test_force_bounds_are_one_number_or_one_per_cable(barge):
    rig = rig_from_params(dict(barge, **{"rig.force_max": [50.0, 40.0, 45.0, 50.0]}))
    assert rig.force_max.tolist() == [50.0, 40.0, 45.0, 50.0]
    assert rig.force_min.tolist() == [1.0] * 4
