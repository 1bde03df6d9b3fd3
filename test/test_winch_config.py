"""controller_config_from_params: rig values, winch_controller keys, per-winch overrides, errors;
the run-time parameter rule (four switches, everything else read-only, the most specific key
deciding as at start-up)."""
from __future__ import annotations

import pytest
from reathm_common.params import ParameterError

from reathm_winch_driver.config import (
    READ_ONLY_REASON,
    RUNTIME_PARAMETERS,
    apply_runtime_parameters,
    controller_config_from_params,
    runtime_parameter,
    runtime_parameter_names,
    winch_controller_key,
)
from reathm_winch_driver.controllers import WinchForceController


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
    ("winch_controller.winch_1.velocity_saturation", "fast",
     "winch_controller.winch_1.velocity_saturation"),
    ("winch_controller.winch_1.prediction.horizon", 0.9,
     "winch_controller.winch_1.prediction.horizon"),
])
def test_errors_name_the_key(key, value, named):
    with pytest.raises(ParameterError) as error:
        controller_config_from_params(_params(**{key: value}), "winch_1")
    assert error.value.key == named


def test_unknown_winch_is_a_parameter_error():
    with pytest.raises(ParameterError) as error:
        controller_config_from_params(_params(), "winch_9")
    assert "winch_9" in str(error.value)


# ---------------------------------------------------------------- run-time parameter changes
def _controller(winch="winch_1", **overrides):
    params = _params(**{"winch_controller.controller": "feedforward", **overrides})
    return WinchForceController(controller_config_from_params(params, winch))


def _state(controller):
    return (controller.controller, controller.horizon.enabled, controller.spring.mode,
            controller.model.mode)


def test_the_four_switches_are_the_run_time_parameters():
    assert set(RUNTIME_PARAMETERS) == {"controller", "prediction.adaptive",
                                       "spring_estimator.mode", "model_estimator.mode"}
    # The scenario player switches the controllers through exactly these keys.
    from reathm_sim import scenario_player
    for key in (scenario_player.CONTROLLER_PARAMETER, scenario_player.ADAPTIVE_PARAMETER,
                scenario_player.SPRING_MODE_PARAMETER, scenario_player.MODEL_MODE_PARAMETER):
        assert runtime_parameter(key, "winch_1") is not None


@pytest.mark.parametrize("prefix", ["winch_controller.", "winch_controller.winch_1."])
def test_run_time_switches_apply_under_the_common_and_the_own_winch_key(prefix):
    controller = _controller()
    assert _state(controller) == ("feedforward", False, "adapt", "adapt")
    result = apply_runtime_parameters(controller, "winch_1", [
        (prefix + "controller", "model_correcting"), (prefix + "prediction.adaptive", True),
        (prefix + "spring_estimator.mode", "freeze"), (prefix + "model_estimator.mode",
                                                       "offline")])
    assert result.successful and result.reason == ""
    assert _state(controller) == ("model_correcting", True, "freeze", "offline")


@pytest.mark.parametrize("key, value", [
    ("winch_controller.prediction.horizon", 0.01),
    ("winch_controller.winch_1.control_period", 0.01),
    ("winch_controller.winch_2.controller", "predictive"),     # another winch's key
    ("winch_controller.safety.state_timeout", 1.0),
    ("rig.force_max", 100.0),
    ("winch_name", "winch_2"),
    ("use_sim_time", True),
    ("winch_controller.controler", "predictive"),              # not a parameter at all
])
def test_every_other_parameter_is_refused_as_read_only(key, value):
    controller = _controller()
    result = apply_runtime_parameters(controller, "winch_1", [(key, value)])
    assert not result.successful
    assert result.reason == f"parameter '{key}': {READ_ONLY_REASON}"
    assert READ_ONLY_REASON == "read-only: takes effect only at start-up"
    assert _state(controller) == ("feedforward", False, "adapt", "adapt")


@pytest.mark.parametrize("key, value, problem", [
    ("winch_controller.controller", "pid", "must be one of ['feedforward', 'predictive'"),
    ("winch_controller.prediction.adaptive", "yes", "expected true or false"),
    ("winch_controller.winch_1.spring_estimator.mode", "learn", "must be one of ['adapt'"),
    ("winch_controller.model_estimator.mode", 3, "expected a non-empty string"),
])
def test_a_bad_value_is_refused_naming_the_key(key, value, problem):
    controller = _controller()
    result = apply_runtime_parameters(controller, "winch_1", [(key, value)])
    assert not result.successful
    assert result.reason.startswith(f"parameter '{key}': ") and problem in result.reason
    assert _state(controller) == ("feedforward", False, "adapt", "adapt")


def test_a_refused_change_applies_none_of_the_set_and_names_each_refusal():
    controller = _controller()
    result = apply_runtime_parameters(controller, "winch_1", [
        ("winch_controller.controller", "predictive"),
        ("winch_controller.prediction.horizon", 0.01),
        ("winch_controller.spring_estimator.mode", "learn")])
    assert not result.successful
    assert "winch_controller.prediction.horizon': read-only" in result.reason
    assert "winch_controller.spring_estimator.mode': must be one of" in result.reason
    assert _state(controller) == ("feedforward", False, "adapt", "adapt")
    assert apply_runtime_parameters(controller, "winch_1", []).successful


# ---------------------------------------------------------------- one precedence rule
def test_the_most_specific_key_present_decides():
    common, own = "winch_controller.controller", "winch_controller.winch_1.controller"
    assert winch_controller_key("controller", "winch_1", {common}) == common
    assert winch_controller_key("controller", "winch_1", {common, own}) == own
    assert winch_controller_key("controller", "winch_1", {own}) == own
    assert winch_controller_key("controller", "winch_2", {common, own}) == common
    assert winch_controller_key("controller", "winch_1", ()) == common


def test_a_common_change_at_run_time_leaves_a_per_winch_setting_as_at_start_up():
    """Start-up: winch_controller.winch_1.controller = feedforward wins over the common
    predictive. Run time: setting the common key again must not undo that (before, it
    switched winch_1 to the common value)."""
    params = _params(**{"winch_controller.controller": "predictive",
                        "winch_controller.winch_1.controller": "feedforward",
                        "winch_controller.winch_1.prediction.adaptive": False})
    controller = WinchForceController(controller_config_from_params(params, "winch_1"))
    assert controller.controller == "feedforward"
    held = [name for name in runtime_parameter_names("winch_1") if name in params] + [
        f"winch_controller.{key}" for key in RUNTIME_PARAMETERS]   # the node declares these
    result = apply_runtime_parameters(controller, "winch_1", [
        ("winch_controller.controller", "model_correcting"),
        ("winch_controller.prediction.adaptive", True),
        ("winch_controller.spring_estimator.mode", "freeze")], present=held)
    assert result.successful and result.reason == ""
    assert result.overridden == ("winch_controller.controller",
                                 "winch_controller.prediction.adaptive")
    # what start-up would build from the parameters as they now are
    after = dict(params, **{"winch_controller.controller": "model_correcting",
                            "winch_controller.prediction.adaptive": True,
                            "winch_controller.spring_estimator.mode": "freeze"})
    restarted = controller_config_from_params(after, "winch_1")
    assert _state(controller) == (restarted.controller, restarted.prediction.adaptive,
                                  restarted.spring_estimator.mode, restarted.model_estimator.mode)
    assert _state(controller) == ("feedforward", False, "freeze", "adapt")
    # the per-winch key itself changes the winch
    result = apply_runtime_parameters(controller, "winch_1", [
        ("winch_controller.winch_1.controller", "predictive")], present=held)
    assert result.successful and result.overridden == ()
    assert controller.controller == "predictive"


def test_in_one_set_the_per_winch_change_wins_in_either_order():
    for order in (1, -1):
        controller = _controller()
        changes = [("winch_controller.winch_1.controller", "predictive"),
                   ("winch_controller.controller", "model_correcting")][::order]
        result = apply_runtime_parameters(controller, "winch_1", changes)
        assert result.successful and result.overridden == ("winch_controller.controller",)
        assert controller.controller == "predictive"


def test_an_overridden_common_change_is_still_checked():
    controller = _controller()
    result = apply_runtime_parameters(
        controller, "winch_1", [("winch_controller.controller", "pid")],
        present={"winch_controller.winch_1.controller"})
    assert not result.successful and "must be one of" in result.reason
    assert controller.controller == "feedforward"
