"""controller_config_from_params: rig values, winch_controller keys, per-winch overrides, errors."""
from __future__ import annotations

import pytest
from reathm_common.params import ParameterError

from reathm_winch_driver.config import controller_config_from_params


def _params(**overrides):
    params = {
        "rig.name": "test_rig",
        "rig.cable_names": ["winch_1", "winch_2"],
        "rig.controlled_dofs": ["z"],
        "rig.force_min": 1.0,
        "rig.force_max": [20.0, 30.0],
        "rig.safe_pretension": 3.0,
    }
    for name in ("winch_1", "winch_2"):
        params.update({
            f"rig.{name}.exit_point": [0.0, 0.0, 0.0],
            f"rig.{name}.anchor": [0.0, 0.0, 0.0],
            f"rig.{name}.drum_radius": 0.06,
            f"rig.{name}.spring_stiffness": 8.0,
            f"rig.{name}.spring_offset": 0.1,
        })
    params.update(overrides)
    return params


def test_defaults_follow_j3_and_the_rig():
    config = controller_config_from_params(_params(), "winch_2")
    assert config.winch_name == "winch_2"
    assert config.spring_stiffness == 8.0 and config.spring_offset == 0.1
    assert config.safety.force_min == 1.0 and config.safety.force_max == 30.0
    assert config.safety.safe_pretension == 3.0
    assert config.prediction.window == 23 and config.prediction.order == 3
    assert config.spring_estimator.buffer_size == 1000
    assert config.spring_estimator.sample_interval == 0.04
    assert config.spring_estimator.stiffness_bounds == (4.0, 16.0)
    assert config.controller == "model_correcting"


def test_per_winch_key_wins_over_the_common_key():
    params = _params(**{"winch_controller.prediction.horizon": 0.02,
                        "winch_controller.winch_1.prediction.horizon": 0.01,
                        "winch_controller.controller": "predictive"})
    assert controller_config_from_params(params, "winch_1").prediction.horizon == 0.01
    assert controller_config_from_params(params, "winch_2").prediction.horizon == 0.02
    assert controller_config_from_params(params, "winch_2").controller == "predictive"


@pytest.mark.parametrize("key, value, named", [
    ("winch_controller.controller", "pid", "winch_controller.controller"),
    ("winch_controller.prediction.window", 3, "winch_controller.prediction.window"),
    ("winch_controller.prediction.horizon", 0.2, "winch_controller.prediction.horizon"),
    ("winch_controller.spring_estimator.mode", "learn", "winch_controller.spring_estimator.mode"),
    ("winch_controller.model_estimator.offline_coefficients", [0.1, 0.2],
     "winch_controller.model_estimator.offline_coefficients"),
    ("winch_controller.safety.state_timeout", -1.0, "winch_controller.safety.state_timeout"),
    ("winch_controller.spring_estimator.stiffness_bounds", [9.0, 12.0],
     "winch_controller.spring_estimator.stiffness_bounds"),
    ("winch_controller.winch_1.velocity_saturation", "fast", "winch_controller.winch_1.velocity_saturation"),
    ("winch_controller.winch_1.prediction.horizon", 0.9, "winch_controller.winch_1.prediction.horizon"),
])
def test_errors_name_the_key(key, value, named):
    with pytest.raises(ParameterError) as error:
        controller_config_from_params(_params(**{key: value}), "winch_1")
    assert error.value.key == named


def test_unknown_winch_is_a_parameter_error():
    with pytest.raises(ParameterError) as error:
        controller_config_from_params(_params(), "winch_9")
    assert "winch_9" in str(error.value)
