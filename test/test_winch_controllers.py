"""WinchForceController: the control laws (7), (17), (21), switching, bounds and safe mode.

The closed-loop cases use a minimal transmission written out here (J-3 eq. (5) with the servo
as a whole-cycle pure delay and a prescribed drum angle), so that the expected errors have
closed forms (Remark 1); the full rig lives in test_cosim_*.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import numpy as np
import pytest

from reathm_winch_driver.config import SafetyConfig, WinchControllerConfig
from reathm_winch_driver.controllers import WinchForceController

PERIOD = 0.005
STIFFNESS = 8.0
OFFSET = 0.1


def _config(**changes) -> WinchControllerConfig:
    config = WinchControllerConfig(
        winch_name="winch_1", spring_stiffness=STIFFNESS, spring_offset=OFFSET,
        safety=SafetyConfig(force_min=1.0, force_max=20.0, safe_pretension=3.0,
                            state_timeout=0.05, target_timeout=0.5, recovery_time=0.05),
        controller="feedforward")
    return replace(config, **changes)


def _warm(controller: WinchForceController, drum=lambda t: 0.5, count=40, force=8.0):
    output = None
    for k in range(count):
        time = k * PERIOD
        controller.observe(time, drum(time), drum(time) + 1.1, force)
        output = controller.command(time, 8.0)
    return output


class DelayedTransmission:
    """theta_s(t_k) = theta_c(t_{k - delay_cycles}); f = k (theta_s - theta_w - theta_0)
    + k1 sin theta_w + k2 cos theta_w - c_s sgn(theta_w_dot) + noise."""

    def __init__(self, delay_cycles: int, drum, drum_rate, angle_force=(0.0, 0.0),
                 coulomb=0.0, noise=0.0, seed=1, stiffness=lambda t: STIFFNESS):
        self.commands = deque([drum(0.0) + 1.0 + OFFSET] * delay_cycles)
        self.drum, self.drum_rate = drum, drum_rate
        self.angle_force, self.coulomb, self.noise = angle_force, coulomb, noise
        self.stiffness = stiffness
        self.rng = np.random.default_rng(seed)

    def sample(self, time: float) -> tuple[float, float, float]:
        shaft = self.commands[0] if self.commands else None
        drum = self.drum(time)
        force = (self.stiffness(time) * (shaft - drum - OFFSET)
                 + self.angle_force[0] * math.sin(drum) + self.angle_force[1] * math.cos(drum)
                 - self.coulomb * math.copysign(1.0, self.drum_rate(time))
                 + self.noise * self.rng.standard_normal())
        return drum, shaft, force

    def apply(self, command: float) -> None:
        self.commands.popleft()
        self.commands.append(command)


def _run(controller, plant, duration, start=0.0, target=lambda t: 8.0):
    errors, times = [], []
    for k in range(int(round(duration / PERIOD))):
        time = start + k * PERIOD
        drum, shaft, force = plant.sample(time)
        controller.observe(time, drum, shaft, force)
        output = controller.command(time, target(time))
        plant.apply(output.shaft_angle_command)
        errors.append(output.force_error)
        times.append(time)
    return np.array(times), np.array(errors), output


def _harmonic(amplitude, period):
    omega = 2.0 * math.pi / period
    return (lambda t: 2.0 + amplitude * math.sin(omega * t),
            lambda t: amplitude * omega * math.cos(omega * t))


def test_feedforward_is_eq7():
    controller = WinchForceController(_config())
    output = _warm(controller)
    assert not output.safe_mode and output.reasons == ()
    assert output.shaft_angle_command == pytest.approx(0.5 + 8.0 / STIFFNESS + OFFSET, abs=1e-12)
    assert output.controller == "feedforward"
    assert output.commanded_force == pytest.approx(8.0)


def test_predictive_extrapolates_a_cubic_drum_angle_exactly():
    controller = WinchForceController(_config(controller="predictive"))

    def cubic(t):
        return 0.3 + 2.0 * t - 1.5 * t ** 2 + 0.7 * t ** 3

    output = _warm(controller, cubic, count=60)
    last = 59 * PERIOD
    horizon = controller.config.prediction.horizon
    assert output.prediction_horizon == horizon
    assert output.position_feedforward == pytest.approx(cubic(last + horizon), abs=1e-9)
    assert output.shaft_angle_command == pytest.approx(cubic(last + horizon) + 1.0 + OFFSET,
                                                       abs=1e-9)
    assert output.drum_velocity == pytest.approx(2.0 - 3.0 * last + 2.1 * last ** 2, abs=1e-7)


def test_model_correcting_subtracts_xm_beta_m_at_the_predicted_angle():
    from reathm_winch_driver.config import ModelEstimatorConfig
    beta = (0.05, 0.08, -0.04, -0.06)
    config = _config(controller="model_correcting", velocity_saturation=0.1,
                     model_estimator=ModelEstimatorConfig(mode="offline",
                                                          offline_coefficients=beta))
    controller = WinchForceController(config)

    def ramp(t):
        return 0.2 + 1.5 * t

    output = _warm(controller, ramp, count=60)
    predicted = ramp(59 * PERIOD + config.prediction.horizon)
    model = beta[0] + beta[1] * math.sin(predicted) + beta[2] * math.cos(predicted) + beta[3] * 1.0
    assert output.model_coefficients == pytest.approx(beta)
    assert output.shaft_angle_command == pytest.approx(
        predicted + 8.0 / STIFFNESS + OFFSET - model / STIFFNESS, abs=1e-9)


def test_select_switches_at_run_time_and_rejects_unknown_names():
    controller = WinchForceController(_config())
    _warm(controller, lambda t: 0.2 + 1.5 * t, count=60)
    for name in ("predictive", "model_correcting", "feedforward"):
        controller.select(name)
        controller.observe(0.3, 0.2 + 1.5 * 0.3, 2.0, 8.0)
        assert controller.command(0.3, 8.0).controller == name
    with pytest.raises(ValueError, match="controller must be one of"):
        controller.select("pid")


def test_out_of_bounds_target_is_clamped_and_reported():
    controller = WinchForceController(_config())
    _warm(controller)
    controller.observe(0.2, 0.5, 1.6, 8.0)
    output = controller.command(0.2, 55.0)
    assert output.target_force == 20.0
    assert output.commanded_force == pytest.approx(20.0)
    assert any("clamped" in reason for reason in output.reasons)


@pytest.mark.parametrize("bad", ["state", "target"])
def test_non_finite_input_holds_the_safe_pretension_and_recovers(bad):
    controller = WinchForceController(_config(controller="predictive"))
    _warm(controller, count=40)
    time = 40 * PERIOD
    if bad == "state":
        controller.observe(time, math.nan, 1.6, 8.0)
        output = controller.command(time, 8.0)
    else:
        controller.observe(time, 0.5, 1.6, 8.0)
        output = controller.command(time, math.inf)
    assert output.safe_mode
    assert output.shaft_angle_command == pytest.approx(0.5 + 3.0 / STIFFNESS + OFFSET)
    assert output.reason.startswith("non-finite")
    modes = []
    for k in range(41, 70):
        time = k * PERIOD
        controller.observe(time, 0.5, 1.6, 8.0)
        modes.append(controller.command(time, 8.0).safe_mode)
    assert modes[0] and not modes[-1]
    released = (41 + modes.index(False)) * PERIOD
    assert released - 41 * PERIOD == pytest.approx(0.05, abs=PERIOD + 1e-9)


def test_stale_state_and_estop_hold_the_safe_pretension():
    controller = WinchForceController(_config())
    _warm(controller)
    output = controller.command(39 * PERIOD + 0.2, 8.0)     # no winch state for 0.2 s
    assert output.safe_mode and output.reason.startswith("winch state stale")
    assert output.commanded_force == pytest.approx(3.0)
    _warm(controller, count=1)
    controller.set_estop(True)
    controller.observe(0.5, 0.5, 1.6, 8.0)
    output = controller.command(0.5, 8.0)
    assert output.safe_mode and "e-stop engaged" in output.reasons
    assert output.shaft_angle_command == pytest.approx(0.5 + 3.0 / STIFFNESS + OFFSET)


def test_asked_force_never_leaves_the_bounds_whatever_the_model_terms():
    from reathm_winch_driver.config import ModelEstimatorConfig
    config = _config(controller="model_correcting",
                     safety=SafetyConfig(force_min=7.9, force_max=8.1, safe_pretension=8.0),
                     model_estimator=ModelEstimatorConfig(
                         mode="offline", coefficient_bound=5.0,
                         offline_coefficients=(3.0, 2.0, 2.0, 2.0)))
    controller = WinchForceController(config)
    drum, rate = _harmonic(1.0, 1.0)
    plant = DelayedTransmission(4, drum, rate)
    for k in range(400):
        time = k * PERIOD
        controller.observe(time, *plant.sample(time))
        output = controller.command(time, 5.0 + 10.0 * math.sin(time))
        plant.apply(output.shaft_angle_command)
        assert 7.9 - 1e-9 <= output.commanded_force <= 8.1 + 1e-9


def test_remark1_delay_error_amplitude_and_prediction_removes_it():
    """(7) with a pure position-feedforward delay tau: f~ = -k tau theta_w_dot (Remark 1);
    one more cycle of delay adds k * 5 ms * speed amplitude; (17) with tau_pred = tau removes
    it."""
    amplitude, period = 0.866, 4.0                # drum speed amplitude 1.36 rad/s, J-3 Test 5
    drum, rate = _harmonic(amplitude, period)
    speed = amplitude * 2.0 * math.pi / period
    error_amplitude = {}
    for cycles in (4, 5):
        controller = WinchForceController(_config())
        _, errors, _ = _run(controller, DelayedTransmission(cycles, drum, rate), 8.0)
        error_amplitude[cycles] = 0.5 * (errors[400:].max() - errors[400:].min())
        assert error_amplitude[cycles] == pytest.approx(STIFFNESS * cycles * PERIOD * speed,
                                                        rel=0.03)
    assert error_amplitude[5] - error_amplitude[4] == pytest.approx(STIFFNESS * PERIOD * speed,
                                                                    rel=0.1)

    config = _config(controller="predictive")
    config = replace(config, prediction=replace(config.prediction, horizon=0.020))
    _, errors, _ = _run(WinchForceController(config), DelayedTransmission(4, drum, rate), 8.0)
    assert 0.5 * (errors[400:].max() - errors[400:].min()) < 0.02 * error_amplitude[4]


def test_adaptive_horizon_settles_at_the_transmission_delay():
    drum, rate = _harmonic(1.0, 4.0)
    config = _config(controller="predictive")
    config = replace(config, prediction=replace(config.prediction, adaptive=True, horizon=0.0,
                                                adaptation_gain=2.0e-2,
                                                horizon_filter_time_constant=1.0))
    controller = WinchForceController(config)
    plant = DelayedTransmission(5, drum, rate, noise=0.02, seed=3)
    _, errors, output = _run(controller, plant, 120.0)
    assert output.prediction_horizon == pytest.approx(0.025, abs=0.0015)
    early = np.mean(np.abs(errors[200:600]))          # 1 s to 3 s, tau_pred still small
    late = np.mean(np.abs(errors[-4000:]))
    assert late < 0.3 * early
