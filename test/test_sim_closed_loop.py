"""In-process closed loop: pose -> w_I -> w_ref -> f_c -> theta_c -> basin, vs the ideal twin.

Chain per 5 ms cycle, as the node graph will run it: motion-capture samples (delayed) ->
the numerical substructure (C-2 eq. 1) -> LoadReferencePredictor (J-3 III-4, horizon 30 ms) ->
least-squares pseudo-inverse about the pretension (C-2 2.1) -> J-3 simple feedforward (7) ->
BasinSimulation (servo delay tau_cs = 15 ms). The winch plants are ideal apart from the delay,
so the only hybrid-vs-twin difference left is the delayed position feedforward, which J-3
Remark 1 says acts as extra damping k_theta_r tau theta_w_dot per cable.
"""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import curve_fit

from reathm_allocation.kinematics import cable_vectors, structure_matrix
from reathm_common.params import load_parameter_files
from reathm_common.rig import rig_from_params
from reathm_numerical.config import (
    load_reference_from_params,
    substructure_from_params,
    substructure_stepper_from_params,
)
from reathm_sim.basin import BasinSimulation
from reathm_sim.config import basin_config_from_params

CONFIG = Path(__file__).resolve().parents[1] / "config"
CYCLE = 0.005
RELEASE = 1.0
DURATION = 16.0


def decay(t, amplitude, rate, frequency, phase, offset):
    return amplitude * np.exp(-rate * t) * np.cos(frequency * t + phase) + offset


def fit_decay(times, signal, frequency_guess):
    parameters, _ = curve_fit(decay, times, signal, p0=[0.2, 0.1, frequency_guess, 0.0, 0.0])
    return parameters[1], parameters[2]          # decay rate sigma (1/s), damped frequency


@pytest.fixture(scope="module")
def run():
    params = load_parameter_files([CONFIG / "rigs" / "barge_configuration_2.yaml",
                                   CONFIG / "experiments" / "barge_surge_decay.yaml"])
    rig = rig_from_params(params)
    substructure = substructure_stepper_from_params(params)
    reference = load_reference_from_params(params)
    config = basin_config_from_params(params)
    ideal_winch = dataclasses.replace(config.winch, drum_inertia=0.0, viscous_damping=0.0,
                                      coulomb_damping=0.0, angle_force=(0.0, 0.0))
    config = dataclasses.replace(
        config, winch=ideal_winch, load_cell=dataclasses.replace(config.load_cell, noise=0.0),
        mocap=dataclasses.replace(config.mocap, position_noise=0.0, angle_noise=0.0))
    sim = BasinSimulation(config, rig, substructure_from_params(params))
    dofs = list(rig.controlled_dofs)
    pretension = np.full(rig.cable_count, rig.safe_pretension)
    target = pretension
    times, hybrid, twin, forces = [], [], [], []
    for k in range(int(round((RELEASE + DURATION) / CYCLE))):
        now = k * CYCLE
        for sample in sim.pop_pose_samples():
            w_ref = reference.push(sample.acquisition_time,
                                   substructure.push(sample.acquisition_time, sample.pose))
            matrix = structure_matrix(sample.pose, rig.exit_points, rig.anchors, dofs)
            target = pretension + np.linalg.pinv(matrix) @ (w_ref[dofs] - matrix @ pretension)
            target = np.clip(target, rig.force_min, rig.force_max)
        for index, (reading, winch) in enumerate(zip(sim.winch_readings(), rig.winches)):
            sim.command(index, now, reading.drum_angle + target[index] / winch.spring_stiffness
                        + winch.spring_offset)
        if now >= RELEASE - 1e-9:
            sim.release()
        sim.advance_to(now + CYCLE)
        if sim.released:
            times.append(sim.time - sim.release_time)
            hybrid.append(sim.pose.copy())
            twin.append(sim.twin_pose.copy())
            forces.append(sim.cable_forces)
    return dict(sim=sim, rig=rig, config=config, reference=reference, times=np.array(times),
                hybrid=np.array(hybrid), twin=np.array(twin), forces=np.array(forces))


def test_loop_releases_from_the_held_offset_with_forces_in_bounds(run):
    assert run["hybrid"][0, 0] == pytest.approx(0.2, abs=1e-4)
    assert run["reference"].warmed_up and run["reference"].reset_count == 0
    rig = run["rig"]
    assert np.all(run["forces"] > rig.force_min) and np.all(run["forces"] < rig.force_max)
    print(f"\ntrue cable forces in [{run['forces'].min():.3f}, {run['forces'].max():.3f}] N")


def test_hybrid_surge_period_and_damping_versus_the_twin(run):
    times, hybrid, twin = run["times"], run["hybrid"], run["twin"]
    config, rig = run["config"], run["rig"]
    mass = config.platform.inertia[0]
    natural = math.sqrt(16.0 / mass)
    sigma_twin, omega_twin = fit_decay(times, twin[:, 0], natural)
    sigma_hybrid, omega_hybrid = fit_decay(times, hybrid[:, 0], natural)
    # the twin is the analytic oscillator: sigma = d / 2M
    assert sigma_twin == pytest.approx(config.platform.damping[0] / (2 * mass), rel=1e-3)

    period_ratio = omega_twin / omega_hybrid
    extra_damping = 2.0 * mass * (sigma_hybrid - sigma_twin)
    # J-3 Remark 1: cable i loses k_theta_r tau theta_w_dot, theta_w_dot = (u_i . v) / r_0;
    # tau = tau_cs + T/2 (the drum angle is held for one 5 ms cycle in theta_c).
    unit_vectors, _, _ = cable_vectors(np.zeros(6), rig.exit_points, rig.anchors)
    tau = config.winch.servo_delay + CYCLE / 2
    predicted = sum(w.spring_stiffness * tau / w.drum_radius * u[0] ** 2
                    for w, u in zip(rig.winches, unit_vectors))
    print(f"\nsurge: twin period {2 * math.pi / omega_twin:.4f} s, hybrid "
          f"{2 * math.pi / omega_hybrid:.4f} s (ratio {period_ratio:.4f}); damping twin "
          f"{2 * mass * sigma_twin:.3f} N s/m, hybrid {2 * mass * sigma_hybrid:.3f} N s/m, "
          f"extra {extra_damping:.3f} vs Remark 1 {predicted:.3f} N s/m")
    assert extra_damping == pytest.approx(predicted, rel=0.15)
    # the period change is the damped-frequency shift of that damping, nothing else
    assert omega_hybrid == pytest.approx(math.sqrt(natural ** 2 - sigma_hybrid ** 2), rel=5e-3)
    assert 1.0 < period_ratio < 1.05
