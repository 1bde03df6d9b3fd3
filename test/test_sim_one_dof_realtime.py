"""The ROS-free cores of the 1-DOF graph: the scenario player (f_c and the controller schedule of
a J-3 run) and the real-time rig (OneDofRig stepped like reathm-cosim, commands applied when
received plus tau_add, the trajectory from release)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from reathm_common.params import ParameterError
from reathm_common.rig import rig_from_params
from reathm_sim.cosim import load_scenario_parameters, simulate_run
from reathm_sim.one_dof_realtime import RealTimeOneDofRig
from reathm_sim.one_dof_rig import OneDofRig, one_dof_rig_parameters_from_params
from reathm_sim.scenario_player import (
    ADAPTIVE_PARAMETER, CONTROLLER_PARAMETER, MODEL_MODE_PARAMETER, SPRING_MODE_PARAMETER,
    ScenarioPlayer, controller_schedule, run_plan_from_params,
)
from reathm_sim.scenarios import scenario_from_params
from reathm_winch_driver.config import controller_config_from_params
from reathm_winch_driver.controllers import WinchForceController

from conftest import REPO

SCENARIOS = REPO / "config" / "scenarios"


def scenario_params(name: str, **overrides):
    params = load_scenario_parameters(SCENARIOS / name)
    params.update(overrides)
    return params


# ---------------------------------------------------------------- the scenario player
def test_test9_schedule_switches_7_17_21_with_the_horizon_adaptation():
    params = scenario_params("test_09_controller_comparison.yaml")
    scenario = scenario_from_params(params)
    schedule = controller_schedule(run_plan_from_params(params, scenario))
    assert [(c.time, c.parameter, c.value) for c in schedule] == [
        (0.0, SPRING_MODE_PARAMETER, "offline"),
        (0.0, MODEL_MODE_PARAMETER, "adapt"),
        (0.0, CONTROLLER_PARAMETER, "feedforward"),
        (0.0, ADAPTIVE_PARAMETER, False),
        (120.0, CONTROLLER_PARAMETER, "predictive"),
        (120.0, ADAPTIVE_PARAMETER, True),
        (240.0, CONTROLLER_PARAMETER, "model_correcting"),   # adaptation stays on: no change
    ]


def test_player_gives_f_c_and_each_change_once_in_order():
    params = scenario_params("test_12_moving_variable_force.yaml")
    scenario = scenario_from_params(params)
    rig = rig_from_params(params)
    player = ScenarioPlayer(scenario, run_plan_from_params(params, scenario), rig, ["winch_1"])
    assert player.duration == 380.0
    for time in (0.0, 59.9, 61.3, 200.0):
        assert player.target_forces(time) == [scenario.target_force(time)]
    assert player.target_forces(61.3)[0] != 8.0                  # sweeping after 60 s
    first = player.due_changes(0.0)
    assert [(c.parameter, c.value) for c in first] == [
        (SPRING_MODE_PARAMETER, "adapt"), (CONTROLLER_PARAMETER, "model_correcting"),
        (ADAPTIVE_PARAMETER, True)]
    assert player.due_changes(30.0) == []
    assert [(c.time, c.phase, c.value) for c in player.due_changes(65.0)] == [(60.0, 1, False)]
    assert player.due_changes(400.0) == []
    assert player.phase_index(59.99) == 0 and player.phase_index(60.0) == 1
    assert player.phase_index(1000.0) == 1
    with pytest.raises(ValueError, match="finite"):
        player.target_forces(math.nan)


def test_player_refuses_a_profile_outside_the_cable_bounds_and_unknown_cables():
    params = scenario_params("demo_can_harmonic_force.yaml",
                             **{"cosim.target_force.amplitude": 8.5})
    scenario = scenario_from_params(params)
    plan = run_plan_from_params(params, scenario)
    rig = rig_from_params(params)
    with pytest.raises(ParameterError, match=r"\[0.5, 17.5\] N, outside \[1, 30\]") as error:
        ScenarioPlayer(scenario, plan, rig, ["winch_1"])
    assert error.value.key == "cosim.target_force.mean"
    ok = scenario_from_params(scenario_params("demo_can_harmonic_force.yaml"))
    with pytest.raises(ParameterError) as error:
        ScenarioPlayer(ok, plan, rig, ["winch_9"])
    assert error.value.key == "force_profile.cables"
    with pytest.raises(ParameterError) as error:
        run_plan_from_params({**params, "experiment.run": "nope"}, scenario)
    assert error.value.key == "experiment.run"


# ---------------------------------------------------------------- the real-time rig
def build_rig(params) -> RealTimeOneDofRig:
    scenario = scenario_from_params(params)
    rig = rig_from_params(params)
    model = OneDofRig(one_dof_rig_parameters_from_params(params), rig,
                      np.random.default_rng(scenario.seed), winch_names=("winch_1", "winch_2"))
    return RealTimeOneDofRig(model, scenario, 0.005)


def test_real_time_rig_reproduces_the_cosim_steps():
    """Released at 0 and commanded at t_k + T_d, it is reathm-cosim's loop exactly."""
    params = scenario_params("test_09_controller_comparison.yaml", **{
        "cosim.main.phase_durations": [2.0, 0.5, 0.5], "one_dof_rig.load_cell.noise": 0.0})
    scenario = scenario_from_params(params)
    plan = run_plan_from_params(params, scenario)
    log = simulate_run(params, scenario, plan)
    real_time = build_rig(params)
    real_time.release(0.0)
    controller = WinchForceController(controller_config_from_params(params, "winch_1"))
    controller.select("feedforward")
    sample = real_time.sample()
    measured = []
    for k in range(int(round(2.0 / 0.005))):
        time = k * 0.005
        measured.append(sample.measured_force)
        controller.observe(time, sample.drum_angle, sample.shaft_angle, sample.measured_force)
        output = controller.command(time, scenario.target_force(time))
        if math.isfinite(output.shaft_angle_command):
            real_time.rig.command(time + 0.005, output.shaft_angle_command)
        (sample,) = real_time.advance_to(time + 0.005)
    np.testing.assert_allclose(measured, log.measured_force[:len(measured)], rtol=0, atol=1e-12)
    assert np.ptp(log.position[:len(measured)]) > 0.01     # the trajectory moved the mass


def test_commands_arrive_when_received_plus_tau_add_and_never_overtake():
    params = scenario_params("test_09_controller_comparison.yaml", **{
        "cosim.added_delay_times": [0.0, 1.0], "cosim.added_delay_values": [0.0, 0.01]})
    real_time = build_rig(params)
    angle = real_time.rig.actuator_1.shaft_angle_at(0.0)
    assert real_time.command(0.3, angle) == pytest.approx(0.3)      # before release: no tau_add
    real_time.release(0.5)
    assert real_time.command(1.2, angle) == pytest.approx(1.2)      # scenario time 0.7 s
    assert real_time.command(1.6, angle) == pytest.approx(1.61)     # scenario time 1.1 s: +10 ms
    assert real_time.command(1.605, angle) == pytest.approx(1.615)
    samples = real_time.advance_to(2.0)
    assert len(samples) == 400 and samples[-1].time == pytest.approx(2.0)
    assert real_time.command(1.0, angle) == pytest.approx(2.01)     # late: applied now + tau_add
    with pytest.raises(ValueError, match="finite"):
        real_time.command(2.1, math.nan)
    with pytest.raises(RuntimeError, match="started"):
        real_time.release(3.0)


def test_actuator_2_holds_until_release_then_follows_the_trajectory():
    real_time = build_rig(scenario_params("test_09_controller_comparison.yaml"))
    held = real_time.advance_to(2.0)
    assert max(abs(sample.position) for sample in held) < 1e-6
    real_time.release(2.0)
    moving = real_time.advance_to(12.0)          # 8 s amplitude ramp, T_2 = 4 s
    assert np.ptp([sample.position for sample in moving]) > 0.02
    assert real_time.scenario_time(12.0) == pytest.approx(10.0)
