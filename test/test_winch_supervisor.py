"""SafetySupervisor: freshness, finiteness, e-stop, recovery and force bounds of theta_c."""
from __future__ import annotations

import math

import pytest

from reathm_winch_driver.config import SafetyConfig
from reathm_winch_driver.supervisor import SafetySupervisor

CONFIG = SafetyConfig(force_min=1.0, force_max=20.0, safe_pretension=3.0,
                      state_timeout=0.05, target_timeout=0.5, recovery_time=0.05)


def _fed(time: float, supervisor: SafetySupervisor | None = None) -> SafetySupervisor:
    supervisor = supervisor or SafetySupervisor(CONFIG)
    supervisor.note_state(time, 1.0, 2.0, 8.0)
    supervisor.note_target(time, 8.0)
    return supervisor


def test_starts_safe_and_leaves_only_after_recovery_time():
    supervisor = SafetySupervisor(CONFIG)
    status = supervisor.evaluate(0.0)
    assert status.safe_mode and "no winch state yet" in status.reasons
    times = [0.005 * k for k in range(20)]
    modes = []
    for time in times:
        _fed(time, supervisor)
        modes.append(supervisor.evaluate(time).safe_mode)
    first_free = times[modes.index(False)]
    assert first_free == pytest.approx(0.05, abs=0.006)
    assert all(not mode for mode in modes[modes.index(False):])


@pytest.mark.parametrize("state", [(math.nan, 2.0, 8.0), (1.0, math.inf, 8.0),
                                   (1.0, 2.0, math.nan)])
def test_non_finite_state_forces_safe_mode_until_fresh_and_finite(state):
    supervisor = SafetySupervisor(CONFIG)
    for k in range(20):
        _fed(0.005 * k, supervisor)
        supervisor.evaluate(0.005 * k)
    assert not supervisor.evaluate(0.095).safe_mode
    assert not supervisor.note_state(0.1, *state)
    status = supervisor.evaluate(0.1)
    assert status.safe_mode and "non-finite winch state" in status.reasons
    # Fresh and finite again: safe until recovery_time has passed with good input.
    _fed(0.105, supervisor)
    assert supervisor.evaluate(0.105).safe_mode
    _fed(0.13, supervisor)
    assert supervisor.evaluate(0.13).safe_mode
    _fed(0.16, supervisor)
    assert not supervisor.evaluate(0.16).safe_mode


def test_stale_state_and_stale_target_are_reported():
    supervisor = _fed(0.0)
    supervisor.evaluate(0.0)
    supervisor.evaluate(0.06)
    supervisor.note_target(0.2, 8.0)
    status = supervisor.evaluate(0.2)
    assert status.safe_mode and any(reason.startswith("winch state stale")
                                    for reason in status.reasons)
    supervisor = _fed(0.0)
    for k in range(1, 200):
        supervisor.note_state(0.005 * k, 1.0, 2.0, 8.0)
    status = supervisor.evaluate(0.995)
    assert any(reason.startswith("target force stale") for reason in status.reasons)


def test_non_finite_target_and_estop():
    supervisor = SafetySupervisor(CONFIG)
    for k in range(30):
        _fed(0.005 * k, supervisor)
        supervisor.evaluate(0.005 * k)
    assert not supervisor.note_target(0.15, math.nan)
    assert "non-finite target force" in supervisor.evaluate(0.15).reasons
    supervisor.note_target(0.155, 8.0)
    supervisor.set_estop(True)
    supervisor.note_state(0.155, 1.0, 2.0, 8.0)
    assert supervisor.evaluate(0.155).reasons == ("e-stop engaged",)
    supervisor.set_estop(False)
    assert supervisor.evaluate(0.16).safe_mode          # recovering
    supervisor.note_state(0.21, 1.0, 2.0, 8.0)
    supervisor.note_target(0.21, 8.0)
    assert not supervisor.evaluate(0.21).safe_mode


def test_backward_time_is_rejected():
    supervisor = _fed(1.0)
    assert not supervisor.note_state(0.9, 1.0, 2.0, 8.0)
    assert "non-finite or backward time" in supervisor.evaluate(1.0).reasons


def test_command_limits_keep_the_asked_force_in_bounds():
    supervisor = SafetySupervisor(CONFIG)
    stiffness, offset, drum = 8.0, 0.1, 5.0
    for command in (-100.0, 5.0, 5.5, 100.0):
        limited = supervisor.limit_command(command, drum, offset, stiffness)
        force = stiffness * (limited - drum - offset)
        assert 1.0 - 1e-12 <= force <= 20.0 + 1e-12
    assert supervisor.limit_command(5.5, drum, offset, stiffness) == 5.5
    # A NaN command never passes the bound: it becomes the safe pretension's eq. (7) angle.
    assert supervisor.limit_command(math.nan, drum, offset, stiffness) == pytest.approx(
        drum + 3.0 / stiffness + offset)
    assert supervisor.clamp_target(50.0) == 20.0 and supervisor.clamp_target(-1.0) == 1.0


def test_safe_command_is_the_eq7_pretension_from_the_last_good_drum_angle():
    supervisor = _fed(0.0)                        # last good drum angle 1.0
    command = supervisor.safe_command(math.nan, 0.1, 8.0)
    assert command == pytest.approx(1.0 + 3.0 / 8.0 + 0.1)
    assert supervisor.safe_command(2.0, 0.1, 8.0) == pytest.approx(2.0 + 3.0 / 8.0 + 0.1)
    assert math.isnan(SafetySupervisor(CONFIG).safe_command(math.nan, 0.1, 8.0))


def test_feedback_plausibility_reach_grows_with_the_time_since_the_last_plausible_sample():
    supervisor = SafetySupervisor(CONFIG, max_drum_speed=10.0, max_shaft_deflection_change=3.0,
                                  sample_period=0.005)
    assert supervisor.note_state(0.0, 1.0, 2.0, 8.0)
    assert supervisor.note_state(0.005, 1.09, 2.0, 8.0)        # reach 10 * (0.005 + 0.005)
    assert not supervisor.note_state(0.01, 2.0, 2.0, 8.0)      # 0.91 rad in 5 ms
    status = supervisor.evaluate(0.01)
    assert status.safe_mode and status.reasons[0].startswith("implausible drum angle jump")
    assert supervisor.last_good_drum_angle == 1.09
    assert supervisor.note_state(0.2, 2.0, 2.0, 8.0)           # 0.91 rad in 0.195 s: possible
    assert not supervisor.note_state(0.205, 2.0, 5.2, 8.0)     # shaft: 3.2 > 0.1 + 3.0 rad
    assert supervisor.evaluate(0.205).reasons[0].startswith("implausible shaft angle jump")
    assert supervisor.note_state(0.21, 2.0, 5.0, 8.0)
    assert supervisor.feedback_faults == 2


def test_receipt_times_ahead_of_the_clock_and_targets_stale_on_arrival_are_bad_input():
    supervisor = _fed(1.0)
    assert supervisor.note_state(1.0, 1.0, 2.0, 8.0, receipt_time=5.0)
    status = supervisor.evaluate(1.0)
    assert status.safe_mode and status.reasons[0].startswith("winch state stamped ahead")
    assert supervisor.note_state(1.005, 1.0, 2.0, 8.0, receipt_time=1.005)
    assert not any("ahead" in reason for reason in supervisor.evaluate(1.005).reasons)
    assert not supervisor.note_target(0.3, 8.0, receipt_time=1.005)     # 0.7 s old on receipt
    assert supervisor.evaluate(1.005).reasons[0].startswith("target force stale")
