"""reathm_bringup.decay: C-2 eqs. 7-8 recover period, mass and damping of a linear decay."""
import numpy as np
import pytest

from reathm_bringup.decay import DecayAnalysisError, analyse_decay


def linear_decay(mass, stiffness, damping, amplitude=0.2, duration=60.0, step=0.005):
    natural = np.sqrt(stiffness / mass)
    ratio = damping / (2.0 * np.sqrt(stiffness * mass))
    damped = natural * np.sqrt(1.0 - ratio ** 2)
    times = np.arange(0.0, duration, step)
    values = amplitude * np.exp(-ratio * natural * times) * (
        np.cos(damped * times) + ratio * natural / damped * np.sin(damped * times))
    return times, values, 2.0 * np.pi / damped


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_recovers_period_mass_and_damping_under_noise(seed):
    times, values, period = linear_decay(16.85, 16.0, 3.0)
    noisy = values + np.random.default_rng(seed).normal(0.0, 2e-4, values.size)
    result = analyse_decay(times, noisy, stiffness=16.0)
    assert result.period == pytest.approx(period, rel=3e-3)
    assert result.mass == pytest.approx(16.85, rel=0.01)
    assert result.damping == pytest.approx(3.0, rel=0.03)
    assert result.decay_rate < 0.0


def test_offset_is_the_fitted_beta_0():
    times, values, _ = linear_decay(16.85, 16.0, 3.0)
    result = analyse_decay(times, values + 0.01, stiffness=16.0)
    assert result.offset == pytest.approx(0.01, abs=5e-4)


def test_a_record_without_swings_is_refused():
    times = np.arange(0.0, 10.0, 0.005)
    with pytest.raises(DecayAnalysisError, match="extrema"):
        analyse_decay(times, 0.2 * np.exp(-times), stiffness=16.0)
    with pytest.raises(DecayAnalysisError, match="stiffness"):
        analyse_decay(times, np.sin(times), stiffness=0.0)
