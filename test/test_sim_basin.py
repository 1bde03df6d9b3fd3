"""BasinSimulation: hybrid barge on four J-3 winches, sensors, and the ideal twin."""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from reathm_allocation.kinematics import structure_matrix
from reathm_common.params import load_parameter_file
from reathm_common.rig import rig_from_params
from reathm_numerical.linear_model import LinearMooringModel
from reathm_numerical.mooring import LinearMooring
from reathm_sim.basin import BasinConfig, BasinSimulation
from reathm_sim.platform import PlatformParameters
from reathm_sim.sensors import LoadCellParameters, MotionCaptureParameters
from reathm_sim.winch_plant import WinchPlantErrors

RIG_FILE = Path(__file__).resolve().parents[1] / "config" / "rigs" / "barge_configuration_2.yaml"
RIG = rig_from_params(load_parameter_file(RIG_FILE))
BARGE = PlatformParameters(mass=15.35, yaw_inertia=5.38, added_mass=(0.77, 1.5, 0.5),
                           damping=(1.6, 4.5, 1.7))
CYCLE = 0.005


def config(**changes):
    values = dict(platform=BARGE, initial_pose=(0.0, 0.0, 0.0), initial_pretension=10.0,
                  winch=WinchPlantErrors(servo_delay=0.015), seed=2)
    values.update(changes)
    return BasinConfig(**values)


def feedforward(sim, time, forces):
    """J-3 eq. (7): theta_c = theta_w + f_c / k_theta_r + theta_0, nominal rig values."""
    for index, (reading, winch) in enumerate(zip(sim.winch_readings(), RIG.winches)):
        sim.command(index, time, reading.drum_angle + forces[index] / winch.spring_stiffness
                    + winch.spring_offset)


def test_initial_condition_is_held_until_release():
    sim = BasinSimulation(config(initial_pose=(0.2, -0.1, 0.05)), RIG,
                          LinearMooringModel(LinearMooring((16, 30, 12))))
    np.testing.assert_allclose(sim.cable_forces, 10.0, rtol=1e-12)
    sim.advance_to(0.5)
    assert sim.time == pytest.approx(0.5) and not sim.released
    np.testing.assert_allclose(sim.pose, [0.2, -0.1, 0, 0, 0, 0.05])
    np.testing.assert_allclose(sim.twin_pose, sim.pose)
    np.testing.assert_allclose(sim.cable_forces, 10.0, rtol=1e-12)
    sim.release()
    sim.release()                                          # idempotent
    assert sim.release_time == pytest.approx(0.5)
    sim.advance_to(0.6)
    assert sim.twin_pose[0] < 0.2 and sim.pose[0] != 0.2   # both move once released


def test_equal_pretension_feedforward_keeps_the_barge_near_equilibrium():
    sim = BasinSimulation(config(), RIG)
    sim.release()
    forces = np.full(4, 10.0)
    for k in range(1600):                                  # 8 s
        feedforward(sim, k * CYCLE, forces)
        sim.advance_to((k + 1) * CYCLE)
    # Table 2.3 is not exactly symmetric (3.05 vs 3.18 m): equal tensions leave a small yaw
    # moment, balanced where the constant-tension cable wrench has no yaw moment.
    yaw_moment = lambda yaw: (structure_matrix(np.array([0, 0, 0, 0, 0, yaw]), RIG.exit_points,
                                               RIG.anchors) @ forces)[5]
    equilibrium_yaw = brentq(yaw_moment, -0.1, 0.1)
    assert -0.02 < equilibrium_yaw < -0.005
    assert sim.pose[5] == pytest.approx(equilibrium_yaw, abs=5e-4)
    assert np.max(np.abs(sim.pose[:2])) < 1e-6             # point-symmetric rig: no drift
    np.testing.assert_allclose(sim.cable_forces, 10.0, atol=0.05)
    assert np.max(np.abs(sim.velocity)) < 1e-3


def test_twin_decays_as_the_analytic_linear_oscillator_and_mocap_reports_the_hybrid():
    stiffness = 16.0
    sim = BasinSimulation(config(initial_pose=(0.2, 0.0, 0.0),
                                 mocap=MotionCaptureParameters(rate=200.0, delay=0.01)),
                          RIG, LinearMooringModel(LinearMooring((stiffness, 30.0, 12.0))))
    sim.advance_to(0.3)
    sim.pop_pose_samples()
    sim.release()
    mass, damping = BARGE.inertia[0], BARGE.damping[0]
    natural = math.sqrt(stiffness / mass)
    zeta = damping / (2.0 * math.sqrt(stiffness * mass))
    damped = natural * math.sqrt(1.0 - zeta ** 2)
    held = sim.pose
    true_poses = {index: held for index in range(61)}      # grid index -> true pose
    samples, errors = [], []
    for k in range(1, 1201):                               # 6 s after release, no commands
        sim.advance_to(0.3 + k * CYCLE)
        true_poses[round(sim.time / CYCLE)] = sim.pose
        samples.extend(sim.pop_pose_samples())
        t = sim.time - 0.3
        analytic = 0.2 * math.exp(-zeta * natural * t) * (
            math.cos(damped * t) + zeta * natural / damped * math.sin(damped * t))
        errors.append(sim.twin_pose[0] - analytic)
        assert sim.twin_pose[1] == 0.0 and sim.twin_pose[5] == 0.0
    assert np.max(np.abs(errors)) < 1e-9
    # motion capture: every 5 ms grid point, delivered 10 ms later, equal to the true pose
    stamps = np.array([sample.acquisition_time for sample in samples])
    np.testing.assert_allclose(np.diff(stamps), CYCLE, atol=1e-9)
    assert stamps[-1] == pytest.approx(sim.time - 0.01)
    for sample in samples:
        np.testing.assert_allclose(sample.pose, true_poses[round(sample.acquisition_time / CYCLE)],
                                   atol=1e-12)
    assert np.ptp([sample.pose[0] for sample in samples]) > 1e-3   # the hybrid moved a bit


def test_a_twin_coupled_once_per_step_decays_as_the_oscillator_within_its_lag():
    """twin_coupling "step" (a model too costly to checkpoint every step, MoorDyn): the load
    of t_k over the whole step, an explicit lag of one step: its damping is off by about
    -K h / 2 = -0.008 N s/m, which over 6 s grows the 0.2 m decay by ~0.2 * 0.008 / (2 m) * 6
    = 3e-4 m against the analytic one (the stage coupling: 1e-9 m)."""
    stiffness = 16.0
    sim = BasinSimulation(config(initial_pose=(0.2, 0.0, 0.0), twin_coupling="step"), RIG,
                          LinearMooringModel(LinearMooring((stiffness, 30.0, 12.0))))
    sim.release()
    mass, damping = BARGE.inertia[0], BARGE.damping[0]
    natural = math.sqrt(stiffness / mass)
    zeta = damping / (2.0 * math.sqrt(stiffness * mass))
    damped = natural * math.sqrt(1.0 - zeta ** 2)
    errors = []
    for k in range(1, 1201):
        sim.advance_to(k * CYCLE)
        t = sim.time
        analytic = 0.2 * math.exp(-zeta * natural * t) * (
            math.cos(damped * t) + zeta * natural / damped * math.sin(damped * t))
        errors.append(sim.twin_pose[0] - analytic)
    assert 1e-4 < np.max(np.abs(errors)) < 5e-4
    with pytest.raises(ValueError, match="twin_coupling"):
        config(twin_coupling="sometimes")


def test_winch_readings_encoders_and_load_cells():
    sim = BasinSimulation(config(load_cell=LoadCellParameters(bias=0.5, noise=0.01),
                                 encoder_counts=4096), RIG)
    readings = sim.winch_readings()
    assert [reading.name for reading in readings] == list(RIG.cable_names)
    resolution = 2 * math.pi / 4096
    for reading, plant in zip(readings, sim.plants):
        assert reading.true_force == pytest.approx(10.0)
        assert reading.measured_force == pytest.approx(10.5, abs=0.06)
        assert abs(reading.shaft_angle - plant.shaft_angle) <= resolution / 2 + 1e-12
        assert reading.shaft_angle / resolution == pytest.approx(
            round(reading.shaft_angle / resolution), abs=1e-9)
    offsets = sim.tare_load_cells(samples=200)
    np.testing.assert_allclose(offsets, 0.5, atol=0.005)
    measured = np.mean([[r.measured_force for r in sim.winch_readings()] for _ in range(100)],
                       axis=0)
    np.testing.assert_allclose(measured, 10.0, atol=0.005)


def test_tare_selects_the_cables_it_names():
    sim = BasinSimulation(config(load_cell=LoadCellParameters(bias=0.5, noise=0.01)), RIG)
    offsets = sim.tare_load_cells(["winch_3", "winch_1"], samples=200)
    np.testing.assert_allclose(offsets, 0.5, atol=0.005)
    assert offsets.shape == (2,)
    tared = [cell.tare_offset for cell in sim.load_cells]
    assert tared[1] == 0.0 and tared[3] == 0.0               # the others keep theirs
    assert tared[0] == pytest.approx(offsets[1]) and tared[2] == pytest.approx(offsets[0])
    shifted = sim.tare_load_cells(["winch_2"], reference_forces=[9.0], samples=200)
    assert shifted[0] == pytest.approx(1.5, abs=0.005)      # reads 9 N where 10 N acts
    for bad, word in [(["winch_9"], "unknown cables \\['winch_9'\\]"),
                      (["winch_1", "winch_1"], "more than once"), ("winch_1", "list of names")]:
        with pytest.raises(ValueError, match=word):
            sim.tare_load_cells(bad)
    with pytest.raises(ValueError, match="reference_forces"):
        sim.tare_load_cells(["winch_4"], reference_forces=[10.0, 10.0])
    assert [cell.tare_offset for cell in sim.load_cells] == [tared[0], shifted[0], tared[2], 0.0]
    everything = sim.tare_load_cells(samples=200)            # empty: every cable, rig order
    assert everything.shape == (4,) and sim.load_cells[3].tare_offset == everything[3]
    np.testing.assert_allclose(everything, 0.5, atol=0.005)


def test_commands_reach_the_right_winch_after_the_servo_delay():
    sim = BasinSimulation(config(), RIG)
    before = sim.cable_forces
    target = sim.plants[2].shaft_angle + 0.25
    sim.command("winch_3", 0.1, target)
    sim.advance_to(0.114)
    np.testing.assert_allclose(sim.cable_forces, before)
    sim.advance_to(0.115)
    assert sim.cable_forces[2] == pytest.approx(10.0 + 8.0 * 0.25)
    np.testing.assert_allclose(sim.cable_forces[[0, 1, 3]], before[[0, 1, 3]])
    with pytest.raises(ValueError, match="unknown cable"):
        sim.command("winch_9", 0.2, 0.0)
    with pytest.raises(ValueError, match="cable index"):
        sim.command(4, 0.2, 0.0)
    with pytest.raises(ValueError, match="shaft_angle"):
        sim.command(0, 0.2, math.nan)
    assert sim.advance_to(0.05) == pytest.approx(0.115)     # the past: nothing happens
    with pytest.raises(ValueError, match="time"):
        sim.advance_to(math.nan)


def _pulled_surge(step, command_time):
    """Surge 0.3 s after a released barge's winch_1 is pulled 0.3 rad at ``command_time``."""
    sim = BasinSimulation(config(step=step), RIG)
    sim.release()
    sim.command(0, command_time, sim.plants[0].shaft_angle + 0.3)
    sim.advance_to(0.3)
    return sim.pose[0]


@pytest.mark.parametrize("phase", [0.0001, 0.0003, 0.0005, 0.0007, 0.0009])
def test_a_command_acts_from_the_instant_it_reaches_the_shaft(phase):
    """J-3 eq. (1): theta_s jumps at t_c + tau_cs, rarely on the 1 ms grid; the RK4 step is
    split there, so the 1 ms simulation agrees with one stepped 40 times finer (unsplit, the
    jump was seen at the stages only: the effective delay snapped to the half step, and the
    surge was off by up to 8e-6 m (0.25 %) here; split, by 3e-14 m)."""
    command_time = 0.050 + phase
    fine = _pulled_surge(0.000025, command_time)
    assert abs(fine) > 1e-4                                 # the pull moves the barge
    assert _pulled_surge(0.001, command_time) == pytest.approx(fine, rel=1e-6, abs=1e-10)


def test_cable_wrench_is_w_of_eq_2_4():
    sim = BasinSimulation(config(initial_pose=(0.3, -0.2, 0.1)), RIG)
    matrix = structure_matrix(sim.pose, RIG.exit_points, RIG.anchors)
    np.testing.assert_allclose(sim.cable_wrench(), matrix @ sim.cable_forces, atol=1e-12)


@pytest.mark.parametrize("changes, word", [(dict(step=0.002), "step"), (dict(step=0.0), "step"),
                                           (dict(initial_pose=(0.0, 0.0)), "initial_pose"),
                                           (dict(initial_pretension=-1.0), "initial_pretension")])
def test_config_is_validated(changes, word):
    with pytest.raises(ValueError, match=word):
        config(**changes)


def test_mocap_samples_due_at_an_instant_go_out_before_the_physics_reaches_it():
    """A real-time caller pops the samples delivered by the next sample instant before it
    integrates up to it (basin_sim's tick): the same samples, at the same instants, as popping
    after the integration; a sample not yet acquired is never popped early."""
    def run(early: bool) -> list[tuple[float, float]]:
        sim = BasinSimulation(config(initial_pose=(0.2, 0.0, 0.0),
                                     mocap=MotionCaptureParameters(rate=200.0, delay=0.01)),
                              RIG, LinearMooringModel(LinearMooring((16.0, 30.0, 12.0))))
        sim.release()
        popped = []
        for k in range(1, 401):
            instant = k * CYCLE
            if early:
                popped += [(instant, sample.acquisition_time)
                           for sample in sim.pop_pose_samples(until=instant)]
            sim.advance_to(instant)
            popped += [(instant, sample.acquisition_time) for sample in sim.pop_pose_samples()]
        return popped
    early, late = run(True), run(False)
    assert early == late and len(early) > 390
    assert all(instant == pytest.approx(acquired + 0.01) for instant, acquired in early)
    sim = BasinSimulation(config(mocap=MotionCaptureParameters(rate=200.0, delay=0.0)), RIG,
                          LinearMooringModel(LinearMooring((16.0, 30.0, 12.0))))
    sim.advance_to(0.1)
    sim.pop_pose_samples()
    assert sim.pop_pose_samples(until=0.2) == []      # with no delay, nothing is acquired yet
    with pytest.raises(ValueError, match="before the simulation time"):
        sim.pop_pose_samples(until=0.05)
