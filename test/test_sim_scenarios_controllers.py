"""The scenario loader checks ``phase_controllers`` against the control-law registry at the time
it loads (reathm_winch_driver.control_laws.control_law_names): a law registered at run time is
a phase like the three of J-3, an unknown name is refused naming the phase's key and the laws."""
from __future__ import annotations

from pathlib import Path

import pytest
from reathm_common.params import ParameterError

from reathm_sim.cosim import load_scenario_parameters, run_scenario
from reathm_sim.scenarios import scenario_from_params
from reathm_winch_driver.control_laws import J3_CONTROL_LAW_NAMES, register_control_law

# The registry fixture (restored after each test) and a law to register, shared with the
# registry's own tests.
from test_winch_control_law_registry import HoldDrumLaw, registry  # noqa: F401

TEST_09 = (Path(__file__).resolve().parents[1] / "config" / "scenarios"
           / "test_09_controller_comparison.yaml")


def _scenario(controllers, durations):
    params = load_scenario_parameters(TEST_09)
    params.update({"cosim.main.phase_controllers": list(controllers),
                   "cosim.main.phase_durations": list(durations),
                   "cosim.main.phase_adaptive": [False] * len(controllers)})
    return params


def test_a_law_registered_at_run_time_is_a_scenario_phase(registry):
    params = _scenario(J3_CONTROL_LAW_NAMES + ("hold_drum",), [120.0] * 4)
    with pytest.raises(ParameterError) as error:
        scenario_from_params(params)                       # not registered yet
    assert error.value.key == "cosim.main.phase_controllers[3]"
    register_control_law("hold_drum", HoldDrumLaw)
    (run,) = scenario_from_params(params).runs
    assert run.phase_controllers == J3_CONTROL_LAW_NAMES + ("hold_drum",)


def test_an_unknown_phase_controller_is_refused_naming_the_key_and_the_laws(registry):
    register_control_law("hold_drum", HoldDrumLaw)
    with pytest.raises(ParameterError) as error:
        scenario_from_params(_scenario(["feedforward", "pid"], [120.0, 120.0]))
    assert error.value.key == "cosim.main.phase_controllers[1]"
    assert f"must be one of {list(J3_CONTROL_LAW_NAMES) + ['hold_drum']}" in error.value.problem
    assert "'pid'" in error.value.problem


def test_reathm_cosim_runs_a_registered_law_beside_the_j3_laws(registry):
    """The co-simulation plays the new law and still compares the three of J-3."""
    register_control_law("hold_drum", HoldDrumLaw)
    params = _scenario(J3_CONTROL_LAW_NAMES + ("hold_drum",), [3.0] * 4)
    params.update({"cosim.trajectory.ramp_time": 1.0, "cosim.warmup": 1.0,
                   "cosim.settle_time": 1.0})
    result = run_scenario(params)
    phases = result["runs"][0]["phases"]
    assert [phase["controller"] for phase in phases] == list(J3_CONTROL_LAW_NAMES) + [
        "hold_drum"]
    assert all(phase["mae_star"] > 0.0 for phase in phases)
    assert any("(7) -> (17) -> (21)" in check["claim"] for check in result["checks"])
