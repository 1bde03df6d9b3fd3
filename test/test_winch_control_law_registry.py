"""The control-law registry is asked when a name is checked: a law registered at run time
(control_laws.register_control_law, after every module imported) is accepted by the
controller configuration, the start-up loader, the run-time ``controller`` parameter and an
already built controller; an unknown name is still refused naming the key and the known laws."""
from __future__ import annotations

from dataclasses import replace

import pytest
from reathm_common.params import ParameterError

from reathm_winch_driver import control_laws
from reathm_winch_driver.config import (
    CONTROLLER_NAMES,
    SafetyConfig,
    WinchControllerConfig,
    apply_runtime_parameters,
    controller_config_from_params,
)
from reathm_winch_driver.control_laws import (
    CONTROL_LAWS,
    J3_CONTROL_LAW_NAMES,
    control_law_names,
    register_control_law,
)
from reathm_winch_driver.controllers import WinchForceController


@pytest.fixture
def registry():
    """The registry as it is, restored after the test (registration is for good otherwise)."""
    saved = dict(CONTROL_LAWS)
    yield CONTROL_LAWS
    CONTROL_LAWS.clear()
    CONTROL_LAWS.update(saved)


class HoldDrumLaw(control_laws.Feedforward):
    """A law registered by a test: eq. (7) under another name."""


def _params(**overrides):
    params = {"rig.name": "r", "rig.cable_names": ["winch_1", "winch_2"],
              "rig.controlled_dofs": ["z"], "rig.force_min": 1.0, "rig.force_max": 20.0,
              "rig.safe_pretension": 3.0}
    for winch in ("winch_1", "winch_2"):
        params.update({f"rig.{winch}.exit_point": [0.0, 0.0, 0.0],
                       f"rig.{winch}.anchor": [0.0, 0.0, 0.0],
                       f"rig.{winch}.drum_radius": 0.06,
                       f"rig.{winch}.spring_stiffness": 8.0})
    params.update(overrides)
    return params


def _config(**changes) -> WinchControllerConfig:
    config = WinchControllerConfig(
        winch_name="winch_1", spring_stiffness=8.0, spring_offset=0.0,
        safety=SafetyConfig(force_min=1.0, force_max=20.0, safe_pretension=3.0),
        controller="feedforward")
    return replace(config, **changes)


def test_the_j3_names_are_fixed_and_the_accepted_names_are_the_registry_now(registry):
    assert CONTROLLER_NAMES == J3_CONTROL_LAW_NAMES == (
        "feedforward", "predictive", "model_correcting")
    assert control_law_names() == J3_CONTROL_LAW_NAMES
    register_control_law("hold_drum", HoldDrumLaw)
    assert control_law_names() == J3_CONTROL_LAW_NAMES + ("hold_drum",)
    assert CONTROLLER_NAMES == J3_CONTROL_LAW_NAMES          # the thesis' three, unchanged


def test_a_law_registered_at_run_time_is_accepted_everywhere(registry):
    built = WinchForceController(_config())                 # before the registration
    register_control_law("hold_drum", HoldDrumLaw)
    assert _config(controller="hold_drum").controller == "hold_drum"
    params = _params(**{"winch_controller.controller": "hold_drum"})
    assert controller_config_from_params(params, "winch_1").controller == "hold_drum"
    result = apply_runtime_parameters(built, "winch_1",
                                      [("winch_controller.controller", "hold_drum")])
    assert result.successful, result.reason
    assert built.controller == "hold_drum"
    assert isinstance(built._law, HoldDrumLaw)


def test_an_unknown_law_is_still_refused_naming_the_key_and_the_known_laws(registry):
    register_control_law("hold_drum", HoldDrumLaw)
    known = list(J3_CONTROL_LAW_NAMES) + ["hold_drum"]
    with pytest.raises(ParameterError) as error:
        controller_config_from_params(_params(**{"winch_controller.controller": "pid"}),
                                      "winch_1")
    assert error.value.key == "winch_controller.controller"
    assert f"must be one of {known}" in error.value.problem
    with pytest.raises(ParameterError) as error:
        controller_config_from_params(
            _params(**{"winch_controller.winch_1.controller": "pid"}), "winch_1")
    assert error.value.key == "winch_controller.winch_1.controller"
    with pytest.raises(ParameterError, match="winch_controller.controller"):
        _config(controller="pid")
    controller = WinchForceController(_config())
    result = apply_runtime_parameters(controller, "winch_1",
                                      [("winch_controller.controller", "pid")])
    assert not result.successful
    assert result.reason.startswith("parameter 'winch_controller.controller': ")
    assert str(known) in result.reason and controller.controller == "feedforward"
    with pytest.raises(ValueError, match="hold_drum"):
        controller.select("pid")


@pytest.mark.parametrize("name, factory, error", [
    ("", HoldDrumLaw, ValueError),
    ("hold drum", HoldDrumLaw, ValueError),
    (3, HoldDrumLaw, ValueError),
    ("predictive", HoldDrumLaw, ValueError),                 # never replaces a law
    ("hold_drum", "HoldDrumLaw", TypeError),
])
def test_a_bad_registration_is_refused_and_changes_nothing(registry, name, factory, error):
    with pytest.raises(error):
        register_control_law(name, factory)
    assert control_law_names() == J3_CONTROL_LAW_NAMES
    assert CONTROL_LAWS["predictive"] is control_laws.Predictive
