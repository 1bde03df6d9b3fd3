"""3-DOF platform dynamics of eq. 2.6: periods, energy, frames, Coriolis terms."""
import math

import numpy as np
import pytest

from reathm_sim.platform import PlatformModel, PlatformParameters, planar_wrench_to_body

BARGE = PlatformParameters(mass=15.35, yaw_inertia=5.38, added_mass=(0.77, 1.5, 0.5),
                           damping=(1.6, 4.5, 1.7))
UNDAMPED = PlatformParameters(mass=15.35, yaw_inertia=5.38, added_mass=(0.77, 1.5, 0.5))


def simulate(model, state, load, duration, step=0.002):
    states, times = [np.array(state, dtype=float)], [0.0]
    for k in range(int(round(duration / step))):
        states.append(model.rk4_step(k * step, states[-1], step, load))
        times.append((k + 1) * step)
    return np.array(times), np.array(states)


def spring(stiffness):
    k = np.asarray(stiffness, dtype=float)
    return lambda time, state: -k * np.asarray(state[:3])


def crossing_times(times, signal):
    index = np.flatnonzero(np.sign(signal[:-1]) * np.sign(signal[1:]) < 0)
    return times[index] - signal[index] * (times[index + 1] - times[index]) / (
        signal[index + 1] - signal[index])


@pytest.mark.parametrize("dof, stiffness", [(0, 16.0), (1, 30.0), (2, 12.0)])
def test_free_decay_period_is_2_pi_sqrt_m_over_k(dof, stiffness):
    model = PlatformModel(UNDAMPED)
    k = np.zeros(3)
    k[dof] = stiffness
    state = np.zeros(6)
    state[dof] = 0.1
    times, states = simulate(model, state, spring(k), duration=15.0)
    crossings = crossing_times(times, states[:, dof])
    measured = 2.0 * np.mean(np.diff(crossings))
    expected = 2.0 * math.pi * math.sqrt(UNDAMPED.inertia[dof] / stiffness)
    assert measured == pytest.approx(expected, rel=1e-4)
    others = [i for i in range(3) if i != dof]
    assert np.max(np.abs(states[:, others])) < 1e-12      # decoupled at zero yaw rate


def test_damped_decay_matches_the_linear_oscillator():
    model = PlatformModel(BARGE)
    mass, stiffness, damping = BARGE.inertia[0], 16.0, BARGE.damping[0]
    times, states = simulate(model, [0.2, 0, 0, 0, 0, 0], spring([stiffness, 0, 0]), 20.0)
    natural = math.sqrt(stiffness / mass)
    zeta = damping / (2.0 * math.sqrt(stiffness * mass))
    damped = natural * math.sqrt(1.0 - zeta ** 2)
    analytic = 0.2 * np.exp(-zeta * natural * times) * (
        np.cos(damped * times) + zeta * natural / damped * np.sin(damped * times))
    np.testing.assert_allclose(states[:, 0], analytic, atol=1e-9)


def test_energy_decays_with_damping_and_is_conserved_without():
    k = np.array([16.0, 30.0, 12.0])
    start = [0.2, -0.1, 0.3, 0.05, 0.1, -0.2]

    def energy(model, states):
        kinetic = np.array([model.kinetic_energy(s[3:]) for s in states])
        return kinetic + 0.5 * np.sum(k * states[:, :3] ** 2, axis=1)

    # with the spring in {a} and the yaw coupling, the stored energy is still 0.5 k eta^2
    damped = PlatformModel(BARGE)
    _, states = simulate(damped, start, spring(k), 10.0)
    total = energy(damped, states)
    assert np.all(np.diff(total) <= 1e-12)
    assert total[-1] < 0.2 * total[0]

    undamped = PlatformModel(UNDAMPED)
    _, states = simulate(undamped, start, spring(k), 10.0)
    total = energy(undamped, states)
    assert np.max(np.abs(total - total[0])) < 1e-8 * total[0]


def test_coriolis_and_munk_terms_conserve_kinetic_energy():
    model = PlatformModel(UNDAMPED)
    no_load = lambda time, state: np.zeros(3)
    _, states = simulate(model, [0, 0, 0, 0.3, 0.1, 0.2], no_load, 5.0)
    energies = [model.kinetic_energy(s[3:]) for s in states]
    assert np.ptp(energies) < 1e-10
    assert abs(states[-1, 5] - 0.2) > 1e-3          # a_u != a_v: the Munk moment turns it


def test_wrench_in_basin_frame_is_rotated_into_the_body():
    np.testing.assert_allclose(planar_wrench_to_body(math.pi / 2, np.array([1.0, 0.0, 0.5])),
                               [0.0, -1.0, 0.5], atol=1e-15)
    # Yawed 90 degrees, a basin-x force pushes the hull sideways: sway inertia m + a_v.
    model = PlatformModel(UNDAMPED)
    force = lambda time, state: np.array([2.0, 0.0, 0.0])
    _, states = simulate(model, [0, 0, math.pi / 2, 0, 0, 0], force, 1.0, step=0.01)
    assert states[-1, 0] == pytest.approx(0.5 * 2.0 / UNDAMPED.inertia[1] * 1.0 ** 2, rel=1e-9)
    assert abs(states[-1, 1]) < 1e-12


def test_box_yaw_inertia():
    assert PlatformParameters.box_yaw_inertia(15.35, 2.0, 0.45) == pytest.approx(5.3757, abs=1e-4)


@pytest.mark.parametrize("kwargs, word", [
    (dict(mass=0.0, yaw_inertia=1.0), "mass"),
    (dict(mass=1.0, yaw_inertia=float("nan")), "yaw_inertia"),
    (dict(mass=1.0, yaw_inertia=1.0, added_mass=(1.0, -1.0, 0.0)), "added_mass"),
    (dict(mass=1.0, yaw_inertia=1.0, damping=(1.0, 1.0)), "damping"),
])
def test_rejects_bad_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        PlatformParameters(**kwargs)
