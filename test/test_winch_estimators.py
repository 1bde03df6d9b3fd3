"""Estimators of J-3 IV-C/IV-D and eqs. (18)-(20): least squares, limits, modes, delays."""
from __future__ import annotations

import math

import numpy as np
import pytest

from reathm_winch_driver.config import (
    DelayEstimatorConfig,
    ModelEstimatorConfig,
    PredictionConfig,
    SpringEstimatorConfig,
)
from reathm_winch_driver.estimators import (
    AdaptiveHorizon,
    DelayEstimator,
    LimitedParameters,
    ModelEstimator,
    SpringEstimator,
    WindowedLeastSquares,
    saturate_unit,
    truncated_sign,
)


def test_windowed_least_squares_recovers_coefficients_and_forgets_old_samples():
    rng = np.random.default_rng(7)
    window = WindowedLeastSquares(2, 200)
    for _ in range(300):                       # the first 100 use other coefficients
        x = rng.normal(size=2) + 50.0          # large offset: the solve centres it
        window.append(x, 9.0 + 2.0 * x[0] - 1.0 * x[1])
    for _ in range(200):
        x = rng.normal(size=2) + 50.0
        window.append(x, 1.0 + 0.5 * x[0] + 3.0 * x[1] + 1e-3 * rng.normal())
    assert window.count == 200
    assert window.solve() == pytest.approx([1.0, 0.5, 3.0], abs=0.05)


def test_windowed_least_squares_refuses_a_constant_regressor():
    window = WindowedLeastSquares(1, 50)
    for k in range(50):
        window.append((2.0,), float(k))
    assert window.solve() is None


def test_limited_parameters_rate_limit_and_saturate():
    limited = LimitedParameters((8.0, 0.0), (4.0, -1.0), (16.0, 1.0), (0.1, 0.01))
    limited.set_target((100.0, -0.5))
    limited.step(1.0)
    assert limited.value == pytest.approx([8.1, -0.01])
    for _ in range(200):
        limited.step(1.0)
    assert limited.value == pytest.approx([16.0, -0.5])


def test_overflowing_least_squares_and_non_finite_targets_never_reach_the_values_in_use():
    """A load cell reading 1.7e308 N overflows the solve: no estimate rather than NaN, and a
    non-finite target leaves the rate-limited values where they are (finite, in bounds)."""
    window = WindowedLeastSquares(1, 10)
    for k in range(10):
        window.append((float(k),), 1.7e308)
    assert window.solve() is None
    limited = LimitedParameters((8.0, 0.0), (4.0, -1.0), (16.0, 1.0), (0.1, 0.01))
    limited.set_target((math.nan, 0.5))
    limited.step(1.0)
    assert limited.value == pytest.approx([8.0, 0.0])
    limited.set_target((9.0, math.inf))
    limited.step(1.0)
    assert limited.value == pytest.approx([8.0, 0.0])


def test_sign_helpers():
    assert saturate_unit(0.3) == 0.3 and saturate_unit(4.0) == 1.0 and saturate_unit(-2.0) == -1.0
    assert truncated_sign(0.04, 0.05) == 0.0 and truncated_sign(-0.2, 0.05) == -1.0


def _spring_run(estimator, stiffness_of, offset_of, duration, rng, start=0.0, period=0.005):
    """Fixed drum (configuration 1), harmonic target 9 + 7 sin(2 pi t / 10) (J-3 Table 2)."""
    history = []
    for k in range(int(duration / period)):
        time = start + k * period
        deflection = (9.0 + 7.0 * math.sin(2 * math.pi * time / 10.0)) / 8.0 + 0.1
        shaft = 1.0 + deflection
        force = stiffness_of(time) * (shaft - 1.0 - offset_of(time)) + 0.02 * rng.standard_normal()
        estimator.observe(time, 1.0, shaft, force)
        history.append((time, estimator.stiffness, estimator.offset))
    return np.array(history)


def test_spring_estimator_follows_a_drift_at_the_rate_limit():
    rng = np.random.default_rng(11)
    config = SpringEstimatorConfig(stiffness_bounds=(4.0, 16.0), offset_bounds=(-1.0, 1.0))
    estimator = SpringEstimator(config, 8.0, 0.1)

    def stiffness(t):
        return 8.0 - 0.8 * min(max((t - 60.0) / 30.0, 0.0), 1.0)

    def offset(t):
        return 0.1 + 0.1 * min(max((t - 60.0) / 30.0, 0.0), 1.0)

    history = _spring_run(estimator, stiffness, offset, 180.0, rng)
    assert estimator.estimated_stiffness == pytest.approx(7.2, rel=0.01)
    assert estimator.estimated_offset == pytest.approx(0.2, abs=0.005)
    assert estimator.stiffness == pytest.approx(7.2, rel=0.01)
    steps = np.abs(np.diff(history[:, 1]))
    assert steps.max() <= config.stiffness_rate_limit * 0.005 + 1e-12
    # Frozen: the value in use stays, the estimate is still monitored.
    estimator.set_mode("freeze")
    held = estimator.stiffness
    _spring_run(estimator, lambda t: 9.0, offset, 60.0, rng, start=180.0)
    assert estimator.stiffness == held
    assert estimator.estimated_stiffness == pytest.approx(9.0, rel=0.01)
    # Offline: back to the rig values through the rate limiter.
    estimator.set_mode("offline")
    _spring_run(estimator, lambda t: 9.0, offset, 60.0, rng, start=240.0)
    assert estimator.stiffness == pytest.approx(8.0) and estimator.offset == pytest.approx(0.1)
    with pytest.raises(ValueError, match="mode"):
        estimator.set_mode("learn")


def test_spring_estimator_does_not_estimate_from_a_constant_deflection():
    estimator = SpringEstimator(SpringEstimatorConfig(), 8.0, 0.0)
    for k in range(20000):
        estimator.observe(k * 0.005, 1.0, 2.0, 7.0)
    assert math.isnan(estimator.estimated_stiffness)
    assert estimator.stiffness == 8.0 and "spread" in estimator.status


def test_model_estimator_identifies_f2_and_coulomb_damping():
    """y = f - k (theta_s - theta_w - theta_0) = k1 sin + k2 cos - c_s sgn - c_w theta_w_dot."""
    rng = np.random.default_rng(5)
    estimator = ModelEstimator(ModelEstimatorConfig(), velocity_saturation=0.1)
    k1, k2, coulomb, viscous = 0.08, -0.05, 0.05, 0.01
    for k in range(40000):
        time = k * 0.005
        drum = 3.0 * math.sin(2 * math.pi * time / 7.0)
        rate = 3.0 * 2 * math.pi / 7.0 * math.cos(2 * math.pi * time / 7.0)
        shaft = drum + 1.1
        force = (8.0 * (shaft - drum - 0.1) + k1 * math.sin(drum) + k2 * math.cos(drum)
                 - coulomb * saturate_unit(rate / 0.1) - viscous * rate
                 + 0.02 * rng.standard_normal())
        estimator.observe(time, drum, rate, shaft, force, 8.0, 0.1)
    assert estimator.estimated_coefficients == pytest.approx((0.0, k1, k2, -coulomb), abs=0.005)
    assert estimator.estimated_viscous_damping == pytest.approx(viscous, abs=0.002)
    assert estimator.coefficients == pytest.approx(estimator.estimated_coefficients, abs=1e-9)
    assert estimator.model_force(0.3, 1.0) == pytest.approx(
        k1 * math.sin(0.3) + k2 * math.cos(0.3) - coulomb, abs=0.01)


def test_delay_estimator_eq18_and_eq19():
    """theta_s(t) = theta_w(t - 0.02) + c; f~ = -k 0.02 theta_w_dot (a delayed (7))."""
    estimator = DelayEstimator(DelayEstimatorConfig())
    omega = 2 * math.pi / 3.0
    for k in range(30000):
        time = k * 0.005
        drum = math.sin(omega * time)
        rate = omega * math.cos(omega * time)
        shaft = math.sin(omega * (time - 0.02)) + 1.1
        command = math.sin(omega * (time - 0.005)) + 1.1
        command_rate = omega * math.cos(omega * (time - 0.005))
        force_error = 8.0 * (shaft - drum - 1.1)
        estimator.observe(time, drum, rate, shaft, command, command_rate, force_error, 8.0)
    assert estimator.drum_to_shaft_delay == pytest.approx(0.02, abs=5e-4)
    assert estimator.command_to_shaft_delay == pytest.approx(0.015, abs=5e-4)
    assert estimator.force_error_delay == pytest.approx(0.02, abs=5e-4)


def test_adaptive_horizon_integrates_eq20_saturates_and_filters():
    config = PredictionConfig(horizon=0.01, adaptive=True, adaptation_gain=1e-2, horizon_max=0.03,
                              horizon_filter_time_constant=0.5, horizon_rate_limit=1.0)
    horizon = AdaptiveHorizon(config)
    # Negative f~ while winding in (under-predicted delay) -> tau_pred grows ...
    horizon.update(1.0, -0.5, 1.0)
    assert horizon.raw == pytest.approx(0.015)
    assert 0.01 < horizon.value < horizon.raw
    # ... no adaptation below theta_trunc ...
    raw = horizon.raw
    horizon.update(1.0, -0.5, 0.01)
    assert horizon.raw == raw
    # ... and never beyond tau_max.
    for _ in range(100):
        horizon.update(1.0, -5.0, 1.0)
    assert horizon.raw == 0.03 and horizon.value <= 0.03
    fixed = AdaptiveHorizon(PredictionConfig(horizon=0.02))
    assert fixed.update(1.0, 10.0, 1.0) == 0.02
