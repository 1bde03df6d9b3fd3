"""basin_config_from_params and the experiment / rig files."""
from pathlib import Path

import numpy as np
import pytest

from reathm_common.params import ParameterError, load_parameter_file, load_parameter_files
from reathm_common.rig import rig_from_params
from reathm_sim.basin import BasinSimulation
from reathm_sim.config import basin_config_from_params

CONFIG = Path(__file__).resolve().parents[1] / "config"
EXPERIMENT = CONFIG / "experiments" / "barge_surge_decay.yaml"
RIG = CONFIG / "rigs" / "barge_configuration_2.yaml"

MINIMAL = {"sim.platform.mass": 15.35, "sim.platform.yaw_inertia": 5.38,
           "sim.initial_pose": [0.2, 0.0, 0.0]}


def test_experiment_file_builds_the_simulator():
    params = load_parameter_file(EXPERIMENT)
    config = basin_config_from_params(params)
    assert config.platform.mass == 15.35
    assert config.platform.yaw_inertia == pytest.approx(15.35 * (2.0 ** 2 + 0.45 ** 2) / 12,
                                                        abs=0.01)
    assert config.initial_pose == (0.2, 0.0, 0.0)
    assert config.step == 0.001 and config.winch.servo_delay == 0.015
    assert (config.mocap.rate, config.mocap.delay) == (200.0, 0.01)
    assert params["experiment.duration"] == 60.0
    # the loop-delay horizon is mocap delay + one cycle + servo delay
    assert params["load_reference.horizon"] == pytest.approx(
        config.mocap.delay + params["load_reference.sample_period"] + config.winch.servo_delay)
    sim = BasinSimulation(config, rig_from_params(load_parameter_file(RIG)))
    np.testing.assert_allclose(sim.cable_forces, 10.0, rtol=1e-9)


def test_rig_file_is_table_2_3_configuration_2():
    params = load_parameter_files([RIG, EXPERIMENT])
    rig = rig_from_params(params)
    np.testing.assert_allclose(rig.exit_points, [[4.07, 3.05, 0], [4.07, -3.18, 0],
                                                 [-4.07, 3.18, 0], [-4.07, -3.05, 0]])
    np.testing.assert_allclose(rig.anchors, [[0.18, 0.95, 0], [0.18, -0.95, 0],
                                             [-0.18, 0.95, 0], [-0.18, -0.95, 0]])
    assert rig.controlled_dofs == (0, 1, 5)
    assert not any(key.endswith(".can_node_id") for key in params)   # can.<winch>.node_id
    assert (params["allocation.preferred_force"], params["allocation.alpha"],
            params["allocation.c1"], params["allocation.c2"]) == (10.0, 20.0, 0.1, 0.1)


def test_defaults_of_a_minimal_configuration():
    config = basin_config_from_params(MINIMAL)
    assert config.initial_pretension is None and config.seed == 0
    assert config.winch.spring_stiffness_scale == 1.0 and config.encoder_counts == 0


@pytest.mark.parametrize("changes, key", [
    ({"sim.step": 0.002}, "sim.step"),
    ({"sim.platform.mass": 0.0}, "sim.platform.mass"),
    ({"sim.platform.added_mass": [1.0, -1.0, 0.0]}, "sim.platform.added_mass[1]"),
    ({"sim.platform.damping": [1.0, 1.0]}, "sim.platform.damping"),
    ({"sim.initial_pose": [0.2, 0.0]}, "sim.initial_pose"),
    ({"sim.initial_pretension": -1.0}, "sim.initial_pretension"),
    ({"sim.seed": -1}, "sim.seed"),
    ({"sim.winch.servo_delay": -0.01}, "sim.winch.servo_delay"),
    ({"sim.winch.angle_force": [0.1]}, "sim.winch.angle_force"),
    ({"sim.winch.spring_stiffness_scale": 0.0}, "sim.winch.spring_stiffness_scale"),
    ({"sim.load_cell.noise": -0.1}, "sim.load_cell.noise"),
    ({"sim.load_cell.scale_error": -1.5}, "sim.load_cell.scale_error"),
    ({"sim.mocap.rate": 0.0}, "sim.mocap.rate"),
    ({"sim.mocap.delay": "10 ms"}, "sim.mocap.delay"),
    ({"sim.encoder.counts_per_revolution": 1.5}, "sim.encoder.counts_per_revolution"),
])
def test_errors_name_the_key(changes, key):
    with pytest.raises(ParameterError) as error:
        basin_config_from_params(dict(MINIMAL, **changes))
    assert error.value.key == key


def test_missing_platform_mass_names_the_key():
    params = dict(MINIMAL)
    del params["sim.platform.mass"]
    with pytest.raises(ParameterError) as error:
        basin_config_from_params(params)
    assert error.value.key == "sim.platform.mass"


def test_experiment_plan_defaults_come_from_one_place():
    """basin_sim and one_dof_sim read the experiment keys through experiment_plan_from_params:
    an absent optional key takes the same default for both."""
    from reathm_sim.experiment import (DEFAULT_COMMAND_TIMEOUT, DEFAULT_SETTLE_TIME,
                                       DEFAULT_START_TIMEOUT, ExperimentPlan,
                                       experiment_plan_from_params)
    plan = experiment_plan_from_params({"experiment.duration": 30.0})
    assert plan == ExperimentPlan(30.0, DEFAULT_SETTLE_TIME, DEFAULT_START_TIMEOUT,
                                  DEFAULT_COMMAND_TIMEOUT)
    assert plan.settle_time == 2.0
    # one_dof_sim: the duration comes from the scenario's run, the rest from experiment.*
    from_scenario = experiment_plan_from_params({"experiment.settle_time": 1.0}, duration=42.0,
                                                command_period=0.005)
    assert (from_scenario.duration, from_scenario.settle_time) == (42.0, 1.0)
    with pytest.raises(ParameterError, match="'experiment.duration': missing"):
        experiment_plan_from_params({})
    with pytest.raises(ParameterError) as error:
        experiment_plan_from_params({"experiment.command_timeout": 0.004}, duration=42.0,
                                    command_period=0.005)
    assert error.value.key == "experiment.command_timeout"
    with pytest.raises(ParameterError) as error:
        experiment_plan_from_params({"experiment.settle_time": 90.0}, duration=42.0)
    assert error.value.key == "experiment.settle_time"
