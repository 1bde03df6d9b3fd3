"""Configured values that would drive a cable past its bounds or make a run meaningless or
endless are refused at start-up, naming the key (reathm_common.params.ParameterError); the
shipped configuration stays within every limit.

Forces: every configured force (the safe pretension, the simulator's initial pretension, the
1-DOF rig's initial forces, the scenario's target force f_c) within the rig's [f_min, f_max].
Sizes and rates: durations, sample counts, grid cells, steps, rates and delays within the
documented limits of each loader.
"""
from __future__ import annotations

import glob
from pathlib import Path

import numpy as np
import pytest

from reathm_allocation.config import allocator_from_params
from reathm_allocation.placement.spec import problem_from_params
from reathm_bringup.graph import load_graph
from reathm_common.params import ParameterError, get_float, get_str, load_parameter_file
from reathm_common.params import load_parameter_files
from reathm_common.rig import rig_from_params
from reathm_numerical.config import load_reference_from_params, substructure_from_params
from reathm_sim.basin import BasinSimulation
from reathm_sim.config import basin_config_from_params
from reathm_sim.cosim import check_run_inputs, load_scenario_parameters, run_scenario
from reathm_sim.experiment import experiment_plan_from_params
from reathm_sim.one_dof_rig import OneDofRig, one_dof_rig_parameters_from_params
from reathm_sim.scenarios import scenario_from_params
from reathm_winch_driver.config import controller_config_from_params

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"
BARGE_RIG = CONFIG / "rigs" / "barge_configuration_2.yaml"
EXPERIMENT = CONFIG / "experiments" / "barge_surge_decay.yaml"
TEST_09 = CONFIG / "scenarios" / "test_09_controller_comparison.yaml"
PLACEMENT = CONFIG / "placement" / "j2_barge.yaml"


def barge(**changes):
    """The barge rig and its experiment (rig.force_min 1 N, force_max 50 N)."""
    params = load_parameter_files([BARGE_RIG, EXPERIMENT])
    params.update(changes)
    return params


def scenario_09(**changes):
    """J-3 Test 9 on the 1-DOF rig (f_min 1 N, f_max 30 N), with changes (None: removed)."""
    params = load_scenario_parameters(TEST_09)
    params.update(changes)
    return {key: value for key, value in params.items() if value is not None}



def refused(build, params, key):
    with pytest.raises(ParameterError) as error:
        build(params)
    assert error.value.key == key, str(error.value)
    return error.value


def run_checks(params):
    """What reathm-cosim checks before simulating (no simulation runs)."""
    scenario = scenario_from_params(params)
    rig = rig_from_params(params)
    winch = get_str(params, "cosim.winch", rig.cable_names[0])
    config = controller_config_from_params(params, winch)
    check_run_inputs(scenario, scenario.runs, rig, winch, config.control_period,
                     get_float(params, "cosim.settle_time", 10.0))


# ------------------------------------------------------------------ forces within the bounds
def test_a_safe_pretension_above_f_max_is_refused():
    error = refused(rig_from_params, barge(**{"rig.safe_pretension": 500.0}),
                    "rig.safe_pretension")
    assert "500 N" in str(error) and "50" in str(error)
    refused(rig_from_params, barge(**{"rig.safe_pretension": 0.5}), "rig.safe_pretension")


def test_the_winch_controller_refuses_the_rig_safe_pretension_outside_its_bounds():
    refused(lambda p: controller_config_from_params(p, "winch_1"),
            barge(**{"rig.safe_pretension": 500.0}), "rig.safe_pretension")


@pytest.mark.parametrize("pretension", [500.0, 50.5, 0.5])
def test_an_initial_pretension_outside_the_bounds_is_refused(pretension):
    """By the simulator, against its rig, when it is built at start-up."""
    params = barge(**{"sim.initial_pretension": pretension})
    config = basin_config_from_params(params)
    error = refused(lambda c: BasinSimulation(c, rig_from_params(params)), config,
                    "sim.initial_pretension")
    assert "f_min, f_max" in str(error)


def test_an_initial_pretension_within_the_bounds_is_held():
    params = barge(**{"sim.initial_pretension": 12.0})
    sim = BasinSimulation(basin_config_from_params(params), rig_from_params(params))
    np.testing.assert_allclose(sim.cable_forces, 12.0, rtol=1e-9)


@pytest.mark.parametrize("key, value", [("one_dof_rig.initial_force", 45.0),
                                        ("one_dof_rig.initial_force", 0.5),
                                        ("one_dof_rig.actuator_2_force", 31.0)])
def test_the_one_dof_rig_refuses_initial_forces_outside_the_bounds(key, value):
    params = scenario_09(**{key: value})
    refused(lambda p: OneDofRig(one_dof_rig_parameters_from_params(p), rig_from_params(p),
                                np.random.default_rng(0)), params, key)
    refused(run_scenario, params, key)          # reathm-cosim, before any simulation


@pytest.mark.parametrize("changes, key", [
    ({"cosim.target_force.mean": 80.0}, "cosim.target_force.mean"),
    ({"cosim.target_force.mean": 0.5}, "cosim.target_force.mean"),
    ({"cosim.target_force.mean": 20.0, "cosim.target_force.amplitude": 15.0},
     "cosim.target_force.amplitude"),
])
def test_a_target_force_outside_the_bounds_is_refused_before_the_run(changes, key, monkeypatch):
    import reathm_sim.cosim as cosim

    def no_simulation(*args, **kwargs):
        raise AssertionError("the run was simulated")

    monkeypatch.setattr(cosim, "simulate_run", no_simulation)
    error = refused(run_scenario, scenario_09(**changes), key)
    assert "[1, 30] N" in str(error)


# ------------------------------------------------------------------ reathm-cosim runs
def test_a_phase_shorter_than_the_mae_filter_needs_is_refused():
    # Test 9 settles 20 s into each phase: 20.5 s leave 0.5 s for MAE*.
    params = scenario_09(**{"cosim.main.phase_durations": [20.5, 120.0, 120.0]})
    error = refused(run_checks, params, "cosim.main.phase_durations[0]")
    assert "0.5 s" in str(error)
    params = scenario_09(**{"cosim.main.phase_durations": [120.0, 120.0, 0.01]})
    refused(run_checks, params, "cosim.main.phase_durations[2]")
    run_checks(scenario_09(**{"cosim.main.phase_durations": [21.0, 21.0, 21.0]}))  # 1 s: enough


def test_a_warmup_longer_than_the_run_is_refused():
    refused(run_checks, scenario_09(**{"cosim.warmup": 400.0}), "cosim.warmup")
    refused(run_checks, scenario_09(**{"cosim.warmup": 360.0}), "cosim.warmup")


@pytest.mark.parametrize("key", ["winch_controller.control_period",
                                 "winch_controller.winch_1.control_period"])
@pytest.mark.parametrize("period", [2.0, 0.2, 1e-5, 0.0])
def test_a_control_period_outside_its_range_is_refused(key, period):
    refused(lambda p: controller_config_from_params(p, "winch_1"), scenario_09(**{key: period}),
            key)


def test_reathm_cosim_needs_a_control_period_below_the_mae_filter_nyquist_period():
    params = scenario_09(**{"winch_controller.control_period": 0.05})
    controller_config_from_params(params, "winch_1")             # a valid controller setting
    error = refused(run_checks, params, "winch_controller.control_period")
    assert "10 Hz" in str(error)


@pytest.mark.parametrize("changes, key", [
    ({"cosim.main.phase_durations": [1e12, 120.0, 120.0]}, "cosim.main.phase_durations"),
    ({"cosim.main.phase_durations": [20000.0, 20000.0, 20000.0]}, "cosim.main.phase_durations"),
    # No phase_durations: the run lasts the trajectory sweep.
    ({"cosim.main.phase_controllers": ["feedforward"], "cosim.trajectory.cycles_per_period": 20000,
      "cosim.main.phase_adaptive": [False], "cosim.main.phase_durations": None},
     "cosim.trajectory.periods"),
    ({"cosim.trajectory.cycles_per_period": 10 ** 9}, "cosim.trajectory.cycles_per_period"),
    ({"cosim.trajectory.steps": 10 ** 9, "cosim.trajectory.periods": [4.0, 1.0]},
     "cosim.trajectory.steps"),
    ({"cosim.trajectory.periods": [1e-3]}, "cosim.trajectory.periods"),
    ({"cosim.target_force.periods": [0.05]}, "cosim.target_force.periods"),
    ({"cosim.trajectory.amplitude": 1e6}, "cosim.trajectory.amplitude"),
    ({"cosim.trajectory.ramp_time": 1e12}, "cosim.trajectory.ramp_time"),
    ({"cosim.target_force.start_time": 1e12}, "cosim.target_force.start_time"),
    ({"cosim.warmup": 1e12}, "cosim.warmup"),
    ({"cosim.added_delay_times": [0.0, 10.0], "cosim.added_delay_values": [0.0, 1e9]},
     "cosim.added_delay_values"),
    ({"cosim.runs": [f"run_{index}" for index in range(101)]}, "cosim.runs"),
    ({"cosim.main.phase_controllers": ["feedforward"] * 1001,
      "cosim.main.phase_durations": [1.0] * 1001}, "cosim.main.phase_controllers"),
])
def test_scenario_sizes_that_would_run_for_hours_are_refused(changes, key):
    refused(scenario_from_params, scenario_09(**changes), key)


def test_reathm_cosim_bounds_the_control_cycles_of_a_run():
    # 3 x 4000 s is within the 12 h of a scenario but 2.4 million cycles of 5 ms.
    params = scenario_09(**{"cosim.main.phase_durations": [4000.0, 4000.0, 4000.0]})
    scenario_from_params(params)
    error = refused(run_checks, params, "cosim.main.phase_durations")
    assert "2,000,000" in str(error)


def test_an_unknown_force_controlled_winch_is_named():
    refused(run_scenario, scenario_09(**{"cosim.winch": "winch_9"}), "cosim.winch")


# ------------------------------------------------------------------ the basin simulator
@pytest.mark.parametrize("changes, key", [
    ({"sim.mocap.rate": 1e-9}, "sim.mocap.rate"),
    ({"sim.mocap.rate": 1e12}, "sim.mocap.rate"),
    ({"sim.publish_rate": 1e12}, "sim.publish_rate"),
    ({"sim.publish_rate": 0.01}, "sim.publish_rate"),
    ({"sim.mocap.delay": 1e9}, "sim.mocap.delay"),
    ({"sim.winch.servo_delay": 1e9}, "sim.winch.servo_delay"),
    ({"sim.step": 1e-12}, "sim.step"),
    ({"sim.winch.spring_stiffness_scale": 1e6}, "sim.winch.spring_stiffness_scale"),
    ({"sim.winch.drum_radius_scale": 1e-6}, "sim.winch.drum_radius_scale"),
])
def test_simulator_rates_and_delays_out_of_range_are_refused(changes, key):
    refused(basin_config_from_params, barge(**changes), key)


@pytest.mark.parametrize("changes, key", [
    ({"experiment.duration": 1e12}, "experiment.duration"),
    ({"experiment.start_timeout": 1e9}, "experiment.start_timeout"),
    ({"experiment.settle_time": 60.0, "experiment.start_timeout": 60.0}, "experiment.settle_time"),
    ({"experiment.command_timeout": 5.0, "experiment.settle_time": 2.0},
     "experiment.command_timeout"),
])
def test_experiment_plans_that_cannot_run_are_refused(changes, key):
    refused(experiment_plan_from_params, barge(**changes), key)


# ------------------------------------------------------------------ numerical substructure
@pytest.mark.parametrize("changes, key", [
    ({"load_reference.horizon": 1e9}, "load_reference.horizon"),
    ({"load_reference.horizon": 0.2}, "load_reference.horizon"),    # beyond 23 x 5 ms
    ({"load_reference.sample_period": 2.0}, "load_reference.sample_period"),
    ({"load_reference.window": 10 ** 9}, "load_reference.window"),
    ({"load_reference.order": 20}, "load_reference.order"),
    ({"load_reference.gap_factor": 1e300}, "load_reference.gap_factor"),
    ({"load_reference.weight_scale": 1e-300}, "load_reference.weight_scale"),
    ({"load_reference.weight_offset": -1.0}, "load_reference.weight_offset"),
])
def test_load_reference_settings_out_of_range_are_refused(changes, key):
    refused(load_reference_from_params, barge(**changes), key)


def test_an_excitation_frequency_out_of_range_is_refused():
    params = barge(**{"numerical.excitation.enabled": True, "numerical.excitation.frequency": 1e6,
                      "numerical.excitation.amplitude": [1.0, 1.0, 0.5]})
    refused(substructure_from_params, params, "numerical.excitation.frequency")


# ------------------------------------------------------------------ allocation, controller
@pytest.mark.parametrize("changes, key", [
    ({"allocation.tolerance": 1e300}, "allocation.tolerance"),
    ({"allocation.tolerance": 0.01}, "allocation.tolerance"),
    ({"allocation.max_iterations": 10 ** 9}, "allocation.max_iterations"),
])
def test_allocation_settings_out_of_range_are_refused(changes, key):
    refused(allocator_from_params, barge(**changes), key)


@pytest.mark.parametrize("changes, key", [
    ({"winch_controller.spring_estimator.buffer_size": 10 ** 9},
     "winch_controller.spring_estimator.buffer_size"),
    ({"winch_controller.model_estimator.buffer_size": 10 ** 9},
     "winch_controller.model_estimator.buffer_size"),
    ({"winch_controller.delay_estimator.buffer_size": 10 ** 9},
     "winch_controller.delay_estimator.buffer_size"),
    ({"winch_controller.prediction.window": 10 ** 9}, "winch_controller.prediction.window"),
    ({"winch_controller.prediction.horizon_max": 1e9}, "winch_controller.prediction.horizon_max"),
])
def test_controller_sizes_out_of_range_are_refused(changes, key):
    refused(lambda p: controller_config_from_params(p, "winch_1"), scenario_09(**changes), key)


# ------------------------------------------------------------------ reathm-placement
def placement(**changes):
    params = load_parameter_file(PLACEMENT)
    params.update({f"placement_problem.{key}": value for key, value in changes.items()})
    return params


@pytest.mark.parametrize("changes, key", [
    ({"workspace.grid.spacing": 1e-4}, "workspace.grid.spacing"),
    ({"workspace.grid.yaw_spacing_deg": 1e-4}, "workspace.grid.yaw_spacing_deg"),
    ({"workspace.grid.boundary_points": 10 ** 9}, "workspace.grid.boundary_points"),
    ({"search.parameter_step": 1e-6, "search.refine_step": 1e-6}, "search.parameter_step"),
    ({"search.refine_step": 1e-7}, "search.refine_step"),
    # 4,501 coarse placements x 1,705 check poses: more pose evaluations than allowed.
    ({"search.parameter_step": 0.005, "search.refine_step": 0.005}, "search.parameter_step"),
    ({"search.allocation_tolerance": 1e300}, "search.allocation_tolerance"),
    ({"plots.map_spacing": 1e-3}, "plots.map_spacing"),
    ({"plots.map_yaw_max_deg": 1e6}, "plots.map_yaw_max_deg"),
])
def test_placement_sizes_that_would_run_for_hours_are_refused(changes, key):
    error = refused(problem_from_params, placement(**changes), f"placement_problem.{key}")
    assert str(error).count("\n") == 0


def test_the_plot_limit_does_not_apply_without_plots():
    problem_from_params(placement(**{"plots.map_spacing": 1e-3, "plots.enabled": False}))


# ------------------------------------------------------------------ the shipped configuration
@pytest.mark.parametrize("path", sorted(glob.glob(str(CONFIG / "scenarios" / "*.yaml"))),
                         ids=lambda path: Path(path).name)
def test_every_shipped_scenario_passes_the_run_checks(path):
    params = load_scenario_parameters(path)
    run_checks(params)
    OneDofRig(one_dof_rig_parameters_from_params(params), rig_from_params(params),
              np.random.default_rng(0))


@pytest.mark.parametrize("path", sorted(glob.glob(str(CONFIG / "graphs" / "*.yaml"))),
                         ids=lambda path: Path(path).name)
def test_every_shipped_graph_configuration_loads(path):
    params = load_graph(path).parameters()
    rig = rig_from_params(params)
    for cable in rig.cable_names:
        controller_config_from_params(params, cable)
    if "sim.platform.mass" in params:
        BasinSimulation(basin_config_from_params(params), rig)
        experiment_plan_from_params(params)
        substructure_from_params(params)
        load_reference_from_params(params)
        allocator_from_params(params, rig)
    if "cosim.name" in params:
        scenario_from_params(params)


def test_the_shipped_placement_problem_loads():
    problem = problem_from_params(placement())
    assert problem.workspace.cells().shape[0] == 1231
