"""The winch controller's cycle policy (reathm_winch_driver.cycle_clock): on each f_c; on the
drive's clock while no f_c arrives; a watchdog should the states stop too."""
import math

import pytest

from reathm_winch_driver.cycle_clock import ControlCycleClock

PERIOD = 0.005


def test_before_any_cycle_a_state_and_the_watchdog_start_one():
    clock = ControlCycleClock(PERIOD)
    assert clock.due_on_state(0.0) and clock.due_on_watchdog(0.0)


def test_a_state_starts_a_cycle_only_once_no_f_c_has_for_one_and_a_half_periods():
    clock = ControlCycleClock(PERIOD)
    clock.started(10.0)                                   # an f_c's cycle
    assert not clock.due_on_state(10.0 + 1.4 * PERIOD)    # f_c drive the loop: states wait
    assert clock.due_on_state(10.0 + 1.6 * PERIOD)        # no f_c for 1.5 periods: states do
    assert not clock.due_on_watchdog(10.0 + 2.9 * PERIOD)
    assert clock.due_on_watchdog(10.0 + 3.1 * PERIOD)     # nothing at all for 3 periods
    clock.started(10.0 + 1.6 * PERIOD)                    # the state's cycle counts too
    assert not clock.due_on_state(10.0 + 2.0 * PERIOD)


@pytest.mark.parametrize("period", [0.0, -0.005, math.nan, math.inf])
def test_a_control_period_that_is_not_positive_and_finite_is_refused(period):
    with pytest.raises(ValueError, match="control_period"):
        ControlCycleClock(period)


def test_the_node_and_the_in_process_loop_share_this_policy(repo):
    """Neither keeps a copy of its own (no 1.5-period literal of its own)."""
    for path in ("src/reathm_winch_driver/reathm_winch_driver/nodes/winch_controller.py",
                 "src/reathm_sim/reathm_sim/hybrid_loop.py"):
        text = (repo / path).read_text()
        assert "ControlCycleClock(" in text and "1.5 *" not in text and "3.0 *" not in text
