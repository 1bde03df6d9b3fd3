"""Hostile and corrupt input to the winch force controller core (WinchForceController and its
SafetySupervisor): stamps from the future, non-finite or absurd times and values, drum and
shaft encoder glitches. Every case ends in a reported safe pretension whose commanded spring
deflection from the last plausible drum angle asks for a force inside [f_min, f_max]
(J-3 eq. (5), static term), and normal control resumes once the input is good again.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from reathm_common.params import ParameterError

from reathm_winch_driver.config import (
    SafetyConfig,
    SpringEstimatorConfig,
    WinchControllerConfig,
    controller_config_from_params,
)
from reathm_winch_driver.controllers import WinchForceController
from reathm_winch_driver.supervisor import SafetySupervisor

PERIOD = 0.005
STIFFNESS = 8.0
OFFSET = 0.1
DRUM = 0.5
F_MIN, F_MAX, F_SAFE = 1.0, 20.0, 3.0
SAFE_COMMAND = DRUM + F_SAFE / STIFFNESS + OFFSET        # J-3 eq. (7) at the safe pretension
NORMAL_COMMAND = DRUM + 8.0 / STIFFNESS + OFFSET         # eq. (7) at f_c = 8 N


def _config(**changes) -> WinchControllerConfig:
    config = WinchControllerConfig(
        winch_name="winch_1", spring_stiffness=STIFFNESS, spring_offset=OFFSET,
        safety=SafetyConfig(force_min=F_MIN, force_max=F_MAX, safe_pretension=F_SAFE,
                            state_timeout=0.05, target_timeout=0.5, recovery_time=0.05),
        spring_estimator=SpringEstimatorConfig(stiffness_bounds=(4.0, 16.0),
                                               offset_bounds=(-0.9, 1.1)),
        controller="feedforward")
    return replace(config, **changes)


def _healthy(controller: WinchForceController, start: int, count: int, drum=lambda t: DRUM,
             target=8.0):
    """``count`` healthy cycles from cycle ``start``: state stamped and received at t, f_c at t."""
    outputs = []
    for k in range(start, start + count):
        time = k * PERIOD
        controller.observe(time, drum(time), drum(time) + 1.1, 8.0, time)
        outputs.append(controller.command(time, target, time))
    return outputs


def _warm(controller: WinchForceController, count: int = 40):
    output = _healthy(controller, 0, count)[-1]
    assert not output.safe_mode and output.shaft_angle_command == pytest.approx(NORMAL_COMMAND)
    return output


def _asked_force(output) -> float:
    """k_theta_r (theta_c - theta_fp - theta_0): the force the command asks (J-3 eq. (5))."""
    return output.spring_stiffness * (output.shaft_angle_command - output.position_feedforward
                                      - output.spring_offset)


# ------------------------------------------------------------------ stamps from the future
def test_target_stamped_far_in_the_future_is_rejected_and_staleness_still_detected():
    controller = WinchForceController(_config())
    _warm(controller)
    time = 40 * PERIOD
    controller.observe(time, DRUM, DRUM + 1.1, 8.0, time)
    output = controller.command(time, 8.0, time + 1e6)
    assert output.safe_mode
    assert output.reason.startswith("target force stamped ahead of the clock")
    assert output.shaft_angle_command == pytest.approx(SAFE_COMMAND)
    # Good targets again: normal control after recovery_time.
    outputs = _healthy(controller, 41, 20)
    assert not outputs[-1].safe_mode
    assert outputs[-1].shaft_angle_command == pytest.approx(NORMAL_COMMAND)
    # The f_c stops (the caller repeats the last one it holds, as the node does): stale
    # after target_timeout, as if the future stamp had never been seen.
    last_target = 60 * PERIOD
    for k in range(61, 200):
        time = k * PERIOD
        controller.observe(time, DRUM, DRUM + 1.1, 8.0, time)
        output = controller.command(time, 8.0, last_target)
        if output.safe_mode:
            break
    assert output.safe_mode and output.reason.startswith("target force stale")
    assert time - last_target == pytest.approx(0.5, abs=PERIOD + 1e-9)


def test_target_within_the_tolerance_is_used_but_goes_stale_by_receipt_time():
    controller = WinchForceController(_config())
    _warm(controller)
    received = 40 * PERIOD
    stamp = received + 0.04                     # 40 ms ahead: within future_stamp_tolerance
    controller.observe(received, DRUM, DRUM + 1.1, 8.0, received)
    assert not controller.command(received, 8.0, stamp).safe_mode
    # Repeated, never refreshed: stale target_timeout after it was received, although its
    # stamp is younger than that.
    time = received + 0.5 + 2 * PERIOD
    controller.observe(time, DRUM, DRUM + 1.1, 8.0, time)
    output = controller.command(time, 8.0, stamp)
    assert output.safe_mode and output.reason.startswith("target force stale")
    assert output.shaft_angle_command == pytest.approx(SAFE_COMMAND)


def test_target_receipt_time_given_by_the_caller_is_used():
    controller = WinchForceController(_config())
    _warm(controller)
    time = 40 * PERIOD
    controller.observe(time, DRUM, DRUM + 1.1, 8.0, time)
    # Stamped 0.48 s ago (fresh by its stamp), received 0.52 s ago: stale.
    output = controller.command(time, 8.0, time - 0.48, target_receipt_time=time - 0.52)
    assert output.safe_mode and output.reason.startswith("target force stale")
    output = controller.command(time, 8.0, time + 0.2, target_receipt_time=time)
    assert output.safe_mode and output.reason.startswith("target force stamped ahead")


def test_winch_state_stamped_in_the_future_is_rejected_and_later_states_are_accepted():
    controller = WinchForceController(_config(controller="predictive"))
    _warm(controller, count=60)
    time = 60 * PERIOD
    controller.observe(time + 1e6, DRUM, DRUM + 1.1, 8.0, receipt_time=time)
    output = controller.command(time, 8.0, time)
    assert output.safe_mode
    assert output.reason.startswith("winch state stamped ahead of the clock")
    assert output.shaft_angle_command == pytest.approx(SAFE_COMMAND)
    # Correctly stamped states are not "backwards" of the rejected one: control resumes after
    # recovery_time, not when the clock passes the future stamp.
    outputs = _healthy(controller, 61, 15)
    assert not outputs[-1].safe_mode
    assert outputs[-1].shaft_angle_command == pytest.approx(NORMAL_COMMAND, abs=1e-9)


def test_winch_state_freshness_is_judged_by_receipt_time():
    controller = WinchForceController(_config())
    _warm(controller)
    received = 40 * PERIOD
    controller.observe(received + 0.04, DRUM, DRUM + 1.1, 8.0, receipt_time=received)
    time = received + 0.06          # the stamp is 0.02 s old, the receipt 0.06 s > state_timeout
    output = controller.command(time, 8.0, time)
    assert output.safe_mode and output.reason.startswith("winch state stale")


def test_supervisor_future_stamp_rules():
    supervisor = SafetySupervisor(SafetyConfig(force_min=F_MIN, force_max=F_MAX,
                                               safe_pretension=F_SAFE,
                                               future_stamp_tolerance=0.01))
    assert supervisor.note_state(1.0, DRUM, 1.6, 8.0, receipt_time=1.0)
    assert supervisor.note_state(1.009, DRUM, 1.6, 8.0, receipt_time=1.0)    # within 10 ms
    assert not supervisor.note_state(1.02, DRUM, 1.6, 8.0, receipt_time=1.0)
    assert not supervisor.note_target(1.02, 8.0, receipt_time=1.0)
    assert supervisor.note_target(1.0, 8.0, receipt_time=1.0)
    assert supervisor.future_stamps == 2
    assert not supervisor.note_state(1.01, DRUM, 1.6, 8.0, receipt_time=math.nan)
    assert "non-finite or backward time" in supervisor.evaluate(1.01).reasons


@pytest.mark.parametrize("value", [0.0, -0.1, 1.5, math.nan, math.inf, "soon"])
def test_future_stamp_tolerance_is_validated_at_start_up(value):
    from test_winch_config import _params
    key = "winch_controller.safety.future_stamp_tolerance"
    with pytest.raises(ParameterError) as raised:
        controller_config_from_params(_params(**{key: value}), "winch_1")
    assert raised.value.key == key
    per_winch = "winch_controller.winch_2.safety.future_stamp_tolerance"
    with pytest.raises(ParameterError) as raised:
        controller_config_from_params(_params(**{per_winch: value}), "winch_2")
    assert raised.value.key == per_winch


def test_future_stamp_tolerance_default_and_override():
    from test_winch_config import _params
    config = controller_config_from_params(_params(), "winch_1")
    assert config.safety.future_stamp_tolerance == 0.05
    params = _params(**{"winch_controller.safety.future_stamp_tolerance": 0.2})
    assert controller_config_from_params(params, "winch_1").safety.future_stamp_tolerance == 0.2


# ------------------------------------------------------------------ non-finite and absurd input
@pytest.mark.parametrize("bad_time", [math.nan, math.inf, -math.inf, 1e308, -1e308])
def test_command_with_a_bad_time_holds_the_safe_pretension_and_never_raises(bad_time):
    controller = WinchForceController(_config(controller="predictive"))
    _warm(controller, count=60)
    output = controller.command(bad_time, 8.0)
    assert output.safe_mode and output.reasons
    assert output.shaft_angle_command == pytest.approx(SAFE_COMMAND)
    output = controller.command(bad_time, math.nan, bad_time)
    assert output.safe_mode and output.shaft_angle_command == pytest.approx(SAFE_COMMAND)
    # Good time again: normal control within recovery_time and a few cycles.
    outputs = _healthy(controller, 61, 20)
    assert not outputs[-1].safe_mode
    assert outputs[-1].shaft_angle_command == pytest.approx(NORMAL_COMMAND, abs=1e-9)


@pytest.mark.parametrize("arguments", [
    (math.nan, DRUM, 1.6, 8.0, None), (math.inf, DRUM, 1.6, 8.0, None),
    (0.2, math.inf, 1.6, 8.0, None), (0.2, DRUM, -math.inf, 8.0, None),
    (0.2, DRUM, 1.6, math.nan, None), (0.2, DRUM, 1.6, 8.0, math.nan),
    (0.2, DRUM, 1.6, 8.0, math.inf), (1e308, DRUM, 1.6, 8.0, 0.2),
])
def test_observe_rejects_every_bad_input_without_raising(arguments):
    controller = WinchForceController(_config(controller="model_correcting"))
    _warm(controller, count=40)
    controller.observe(*arguments)
    output = controller.command(0.2, 8.0, 0.2)
    assert output.safe_mode and output.reasons
    assert output.shaft_angle_command == pytest.approx(SAFE_COMMAND)


def test_huge_finite_force_readings_leave_the_estimates_finite_and_bounded():
    """A load cell reading 1e300 N for a while: the least squares overflow, the parameters in
    use stay finite and within their bounds, the command stays bounded."""
    controller = WinchForceController(_config(controller="model_correcting"))
    rng = np.random.default_rng(5)
    for k in range(3000):
        time = k * PERIOD
        drum = DRUM + math.sin(2.0 * time)
        deflection = 1.1 + 0.3 * math.sin(3.1 * time)
        force = 1e300 if 1000 <= k < 1400 else STIFFNESS * (deflection - OFFSET)
        controller.observe(time, drum, drum + deflection, force + rng.normal(0.0, 0.01), time)
        output = controller.command(time, 8.0, time)
        assert 4.0 <= output.spring_stiffness <= 16.0
        assert -0.9 <= output.spring_offset <= 1.1
        assert all(abs(value) <= 1.0 for value in output.model_coefficients)
        assert F_MIN - 1e-9 <= _asked_force(output) <= F_MAX + 1e-9


# ------------------------------------------------------------------ encoder glitches
def test_single_drum_encoder_glitch_is_a_reported_feedback_fault():
    """+100 rad on one drum sample while the force reads 8 N: rejected, safe pretension from the
    last plausible drum angle, reported; the glitch never reaches the command or prediction."""
    controller = WinchForceController(_config(controller="predictive"))
    _warm(controller, count=60)
    time = 60 * PERIOD
    controller.observe(time, DRUM + 100.0, DRUM + 1.1, 8.0, time)
    output = controller.command(time, 8.0, time)
    assert output.safe_mode
    assert output.reason.startswith("implausible drum angle jump")
    assert "last plausible drum angle" in output.reason
    assert output.shaft_angle_command == pytest.approx(SAFE_COMMAND)
    assert output.commanded_force == pytest.approx(F_SAFE)
    assert controller.supervisor.feedback_faults == 1
    outputs = _healthy(controller, 61, 15)
    assert not outputs[-1].safe_mode
    assert outputs[-1].position_feedforward == pytest.approx(DRUM, abs=1e-9)
    assert outputs[-1].shaft_angle_command == pytest.approx(NORMAL_COMMAND, abs=1e-9)


def test_persistent_drum_offset_holds_the_safe_pretension_while_it_cannot_be_motion():
    """Readings stuck 100 rad away: safe pretension from the last plausible drum angle for as
    long as the drum could not have turned that far at max_drum_speed (20 rad/s: 5 s)."""
    controller = WinchForceController(_config())
    _warm(controller)
    for k in range(40, 40 + int(4.9 / PERIOD)):
        time = k * PERIOD
        controller.observe(time, DRUM + 100.0, DRUM + 101.1, 8.0, time)
        output = controller.command(time, 8.0, time)
        assert output.safe_mode and output.reason.startswith("implausible drum angle jump")
        assert output.shaft_angle_command == pytest.approx(SAFE_COMMAND)


def test_shaft_encoder_glitch_is_a_reported_feedback_fault():
    controller = WinchForceController(_config())
    _warm(controller)
    time = 40 * PERIOD
    controller.observe(time, DRUM, DRUM + 101.1, 8.0, time)
    output = controller.command(time, 8.0, time)
    assert output.safe_mode and output.reason.startswith("implausible shaft angle jump")
    assert output.shaft_angle_command == pytest.approx(SAFE_COMMAND)
    assert not _healthy(controller, 41, 15)[-1].safe_mode


def test_fast_but_possible_drum_motion_is_not_a_fault():
    """15 rad/s (below max_drum_speed 20 rad/s), and 5 rad turned during a 0.3 s dropout."""
    controller = WinchForceController(_config())
    outputs = _healthy(controller, 0, 200, drum=lambda t: DRUM + 15.0 * t)
    assert not any(output.safe_mode for output in outputs[20:])
    time = 0.3 + 200 * PERIOD
    outputs = _healthy(controller, int(round(time / PERIOD)), 20,
                       drum=lambda t: DRUM + 15.0 * 199 * PERIOD + 5.0)
    assert not any("implausible" in output.reason for output in outputs)
    assert not outputs[-1].safe_mode


# ------------------------------------------------------------------ fuzz
def test_fuzzed_input_never_raises_and_every_command_is_bounded():
    """Seeded random input: NaN, inf, huge values, stamps and receipt times from the future and
    the past, drum and shaft glitches, mixed with healthy cycles. Every command the core returns
    is finite (a winch state has been seen) and asks a force in [f_min, f_max] from a drum angle
    term within max_drum_speed * tau_pred of the last plausible drum angle; every cycle with
    bad input is in safe mode. Out-of-range but finite values (f_c = 1e308 N, a force reading
    of -1e6 N) are clamped or absorbed by the bounded estimators instead."""
    rng = np.random.default_rng(20240609)
    config = _config(controller="model_correcting")
    controller = WinchForceController(config)
    supervisor = controller.supervisor
    non_finite = [math.nan, math.inf, -math.inf]
    _healthy(controller, 0, 30)
    drum = DRUM
    bad_cycles = 0

    def far() -> float:
        return 10.0 ** rng.uniform(-1, 7)            # 0.1 s to 10^7 s: beyond every tolerance

    for k in range(30, 3030):
        time = k * PERIOD
        drum += 0.01 * math.sin(0.01 * k)
        state = [time, drum, drum + 1.1 + 0.1 * rng.standard_normal(), 8.0, time]
        target = [8.0 + 5.0 * rng.standard_normal(), time]
        command_time = time
        bad = rng.random() < 0.3
        if bad:
            kind = int(rng.integers(7))
            if kind == 0:                                 # non-finite angle or force
                state[1 + int(rng.integers(3))] = non_finite[int(rng.integers(3))]
            elif kind == 1:                               # drum or shaft encoder glitch
                jump = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(1, 6)
                state[1 + int(rng.integers(2))] += jump
            elif kind == 2:                               # state stamp: future, past, non-finite
                state[0] = rng.choice([time + far(), time - far(), rng.choice(non_finite)])
            elif kind == 3:                               # state receipt time
                state[4] = rng.choice([time + far(), time - far(), rng.choice(non_finite)])
            elif kind == 4:                               # non-finite f_c
                target[0] = non_finite[int(rng.integers(3))]
            elif kind == 5:                               # f_c stamp: future, stale, non-finite
                target[1] = rng.choice([time + far(), time - 1.0 - far(), rng.choice(non_finite)])
            else:                                         # the controller's own clock
                command_time = non_finite[int(rng.integers(3))]
        elif rng.random() < 0.05:
            if rng.random() < 0.5:
                target[0] = rng.choice([1e308, -1e308, 1e6, -1e6])
            else:
                state[3] = rng.choice([1e308, -1e308, 1e6, -1e6])
        controller.observe(*state)
        output = controller.command(command_time, *target)
        assert math.isfinite(output.shaft_angle_command)
        assert F_MIN - 1e-9 <= _asked_force(output) <= F_MAX + 1e-9
        reach = config.max_drum_speed * output.prediction_horizon
        assert abs(output.position_feedforward - supervisor.last_good_drum_angle) <= reach + 1e-9
        if bad:
            bad_cycles += 1
            assert output.safe_mode, (k, state, target, command_time)
    assert bad_cycles > 500
    assert supervisor.feedback_faults > 50 and supervisor.future_stamps > 50
    # Healthy input again: normal control.
    outputs = _healthy(controller, 3100, 30, drum=lambda t: drum)
    assert not outputs[-1].safe_mode
