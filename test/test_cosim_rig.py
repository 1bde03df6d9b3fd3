"""The simulated 1-DOF rig of J-3 Fig. 9 and the scenario building blocks."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from reathm_common.params import ParameterError
from reathm_common.rig import rig_from_params

from reathm_sim.cosim import load_scenario_parameters
from reathm_sim.metrics import lowpass, mae_star
from reathm_sim.one_dof_rig import OneDofRig, one_dof_rig_parameters_from_params
from reathm_sim.scenarios import PeriodicSweep, scenario_from_params

SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"


def _params(name="test_09_controller_comparison.yaml", **overrides):
    params = load_scenario_parameters(SCENARIOS / name)
    params.update(overrides)
    return params


def _rig(params):
    return OneDofRig(one_dof_rig_parameters_from_params(params), rig_from_params(params),
                     np.random.default_rng(0))


def test_configuration_1_holds_the_drum_and_the_spring_sets_the_force():
    params = _params(**{"one_dof_rig.configuration": 1, "one_dof_rig.load_cell.noise": 0.0})
    rig = _rig(params)
    rig.command(0.0, rig.actuator_1.shaft_angle + 0.5)
    for _ in range(20):
        rig.advance(0.005)
    sample = rig.sample()
    assert sample.drum_angle == 0.0 and sample.drum_velocity == 0.0
    # f = k_theta_r (theta_s - theta_w - theta_0) (J-3 eq. (5), fixed drum): +0.5 rad -> +0.5 k.
    assert sample.true_force == pytest.approx(8.0 + 0.5 * 8.16, abs=1e-9)
    assert sample.measured_force == pytest.approx(sample.true_force + 0.05, abs=1e-9)


def test_configuration_2_rests_at_equilibrium_without_commands():
    rig = _rig(_params())
    for _ in range(400):
        rig.advance(0.005)
    assert abs(rig.position) < 1e-9 and rig.sample().true_force == pytest.approx(8.0, abs=1e-6)


def test_fast_trajectory_gives_the_drum_speed_of_j3_test5():
    """Actuator 2 tracking Delta_theta_c2 = 2 pi / 3 at T_2 = 4 s moves the end effector about
    10 cm peak to peak with a drum speed amplitude near 1.36 rad/s (J-3 Test 5)."""
    params = _params()
    scenario = scenario_from_params(params)
    rig = _rig(params)
    rest = rig.actuator_2_rest_angle
    speeds, positions = [], []
    for k in range(int(24.0 / 0.005)):
        time = k * 0.005
        # Actuator 1 in force control by eq. (7) with the true spring (adds no stiffness).
        sample = rig.sample()
        rig.command(time + 0.005, sample.drum_angle + 8.0 / 8.16 + 0.02)
        rig.command_actuator_2(time, rest + scenario.trajectory.offset_from_rest(time))
        rig.advance(0.005)
        if time > 12.0:
            speeds.append(rig.sample().drum_velocity)
            positions.append(rig.position)
    assert max(np.abs(speeds)) == pytest.approx(1.36, rel=0.05)
    assert max(positions) - min(positions) == pytest.approx(0.104, rel=0.1)
    # The cable of actuator 1 pays out as the mass rises: theta_w = -z / r_0.
    assert rig.sample().drum_angle == pytest.approx(-rig.position / 0.06, rel=1e-6)


def test_spring_drift_ramps_between_its_times():
    params = _params(**{"one_dof_rig.drift.start": 10.0, "one_dof_rig.drift.end": 20.0,
                        "one_dof_rig.drift.stiffness_change": -0.8,
                        "one_dof_rig.drift.offset_change": 0.1})
    rig = _rig(params)
    assert rig.true_spring_stiffness(5.0) == pytest.approx(8.16)
    assert rig.true_spring_stiffness(15.0) == pytest.approx(7.76)
    assert rig.true_spring_stiffness(30.0) == pytest.approx(7.36)
    assert rig.true_spring_offset(30.0) == pytest.approx(0.12)


@pytest.mark.parametrize("key, value", [("one_dof_rig.configuration", 3),
                                        ("one_dof_rig.mass", -1.0),
                                        ("one_dof_rig.actuator_1.servo_delay", -0.01)])
def test_rig_parameter_errors_name_the_key(key, value):
    with pytest.raises(ParameterError) as error:
        one_dof_rig_parameters_from_params(_params(**{key: value}))
    assert error.value.key == key


def test_periodic_sweep_is_continuous_and_counts_cycles():
    sweep = PeriodicSweep(periods=(4.0, 2.0, 1.0), cycles_per_period=2)
    assert sweep.duration == pytest.approx(14.0)
    assert (sweep.period_at(7.9) == 4.0 and sweep.period_at(8.1) == 2.0
            and sweep.period_at(13.0) == 1.0)
    times = np.linspace(0.0, 13.99, 4000)
    phases = np.array([sweep.phase(t) for t in times])
    assert np.all(np.diff(phases) > 0.0) and np.max(np.diff(phases)) < 0.05
    assert sweep.cycle_index(8.0 + 1e-6) == 2 and sweep.cycle_index(12.0 + 1e-6) == 4
    assert sweep.cycle_index(13.99) == 5
    repeating = PeriodicSweep(periods=(1.0,), repeat=True)
    assert repeating.phase(2.5) == pytest.approx(5.0 * math.pi)


def test_scenario_errors_name_the_key():
    with pytest.raises(ParameterError) as error:
        scenario_from_params(_params(**{
            "cosim.main.phase_controllers": ["feedforward", "bang_bang", "predictive"]}))
    assert error.value.key == "cosim.main.phase_controllers[1]"
    with pytest.raises(ParameterError) as error:
        scenario_from_params(_params(**{"cosim.added_delay_values": [0.01, 0.0],
                                        "cosim.added_delay_times": [0.0, 1.0]}))
    assert error.value.key == "cosim.added_delay_values"
    with pytest.raises(ParameterError) as error:
        load_scenario_parameters(SCENARIOS / "missing.yaml")


def test_mae_star_of_a_biased_sinusoid_is_2a_over_pi():
    """J-3 eq. (6): the bias b_0 is removed; for e = b + A sin, MAE* = 2 A / pi."""
    time = np.arange(0.0, 10.0, 0.005)
    errors = 0.3 + 0.1 * np.sin(2 * math.pi * time)
    assert mae_star(errors) == pytest.approx(0.2 / math.pi, rel=1e-3)
    # The 10 Hz post-processing filter keeps 1 Hz and removes 40 Hz.
    filtered = lowpass(errors + 0.1 * np.sin(2 * math.pi * 40.0 * time), 0.005)
    assert mae_star(filtered[200:-200]) == pytest.approx(0.2 / math.pi, rel=0.02)
    assert math.isnan(mae_star(np.array([])))


def test_cosim_and_the_bag_analysis_share_one_metric():
    """The co-simulation and reathm_bringup.tracking compute MAE* with the same functions."""
    from reathm_bringup import tracking
    from reathm_sim import cosim, metrics
    for name in ("mae_star", "lowpass", "MAE_FILTER_CUTOFF"):
        assert getattr(cosim, name) is getattr(metrics, name)
        assert getattr(tracking, name) is getattr(metrics, name)
