"""The fault matrix: every fault the loop is built to survive, the reaction it must get, and the
test that injects it. Safety code is read first; this table is where a reviewer starts.

In every row the cable forces stay within [f_min, f_max]; "safe pretension" is the J-3 eq. (7)
hold at ``rig.safe_pretension`` from the last plausible drum angle, reached in rate-limited
steps. The tests below check that each row's test exists, so the table cannot drift from them.

Each row: the fault, ``->`` the expected reaction, ``->`` the test(s) that inject it.

**CAN bus and drives (CanopenBridge)**

* forged TPDO: FAULT + position 100 rad, drive enabled
  -> feedback fault latched; shaft stays at the last good target; safe pretension
  -> test_faults_canopen.py
     ::test_forged_fault_frame_keeps_the_shaft_where_the_last_good_target_put_it
* random frames on any COB-ID, lengths 0-8 (fuzz)
  -> every target within [f_min, f_max] at the last plausible drum; steps <= max_speed T
  -> test_faults_canopen_fuzz.py
     ::test_fuzzed_frames_never_drive_a_cable_past_its_bounds
* PDO / heartbeat / EMCY / SDO / NMT of wrong length
  -> rejected before decoding, counted, WARN
  -> test_faults_canopen.py
     ::test_frames_of_the_wrong_length_are_rejected_and_counted
* frame on the bridge's own RPDO COB-ID
  -> rejected, counted
  -> test_faults_canopen.py
     ::test_frame_on_the_bridges_own_rpdo_cob_id_is_rejected
* drum encoder glitch +100 rad
  -> feedback fault latched; targets bounded
  -> test_faults_canopen.py
     ::test_drum_glitch_is_a_feedback_fault_and_bounds_the_targets
* drum reading that stays off
  -> recover() refused until stop()/start()
  -> test_faults_canopen.py
     ::test_drum_reading_that_stays_off_refuses_recover_until_restart
* shaft / drum reading that jumps and stays off, or walks on (an offset encoder on a turning
  drum, past the reference too), through SYNCs sent late, answers bunched, hold-ups, other
  refused readings in between
  -> never taken however long it stays (refused samples earn the reference no credit): the
     reference, the window and the mark that refuses recover() stay; the true drum is still
     followed after a glitch, or a glitch then a near miss, or a glitch then a late SYNC;
     a reference left behind by a stale encoder holds the signal until stop()/start()
  -> test_canopen_policy_refused.py
     ::test_a_reading_that_jumps_and_stays_off_is_never_taken
  -> test_canopen_policy_refused.py
     ::test_a_reading_that_stays_off_answered_twice_an_interval_is_never_taken
  -> test_canopen_policy_refused.py
     ::test_a_reading_that_stays_off_through_a_hold_up_is_never_taken
  -> test_canopen_policy_refused.py
     ::test_a_reading_that_stays_off_among_other_refused_ones_is_never_taken
  -> test_canopen_policy_refused.py
     ::test_an_offset_reading_the_drum_turns_past_the_reference_is_never_taken
  -> test_canopen_policy_refused.py
     ::test_after_a_glitch_the_turning_drum_is_followed
  -> test_canopen_policy_refused.py
     ::test_a_far_glitch_then_a_near_miss_holds_no_true_sample
  -> test_canopen_policy_refused.py
     ::test_a_glitch_ahead_then_a_sync_sent_late_holds_no_true_sample
  -> test_canopen_policy_refused.py
     ::test_a_reference_left_behind_by_a_stale_encoder_holds_the_signal_until_restart
* burst of plausible-looking drum frames, back to back
  -> motion credit once per SYNC: repeats dropped and counted, a walk beyond it latched; the
     reference stays the true drum
  -> test_faults_canopen.py
     ::test_burst_of_plausible_drum_frames_cannot_walk_the_reference
* answers processed 2-3 SYNC intervals late (bridge held up); a SYNC sent late
  -> labelled by their frame timestamp against the SYNC send times: taken, no false fault;
     a late SYNC credits the time the drive had, capped by the feedback timeout
  -> test_canopen_policy_stamps.py
     ::test_answers_processed_two_and_three_intervals_late_are_taken
  -> test_canopen_policy_stamps.py
     ::test_a_sync_sent_late_credits_the_time_the_drive_had
* frames with no usable timestamp, or stamped on another clock
  -> labelled by the interval they are processed in (as without stamps); both counts in
     status(); WARN once when no frame's stamp is usable
  -> test_canopen_policy_stamps.py
     ::test_a_frame_without_a_usable_stamp_is_labelled_by_its_processing_interval
  -> test_canopen_bridge_stamps.py
     ::test_stamps_in_another_clock_fall_back_to_the_processing_interval
  -> test_canopen_policy_stamps.py
     ::test_every_sample_falling_back_to_its_processing_interval_is_reported_once
  -> test_canopen_bridge_stamps.py
     ::test_stamps_in_another_clock_are_reported_once_and_counted_in_the_status
* forged frames timed to walk the drum reference
  -> bounded as without stamps (at most 2 rate-limited steps per SYNC), a jump latched
  -> test_canopen_policy_stamps.py
     ::test_a_forged_walk_is_bounded_as_without_stamps
  -> test_canopen_policy_stamps.py
     ::test_a_genuine_jump_is_latched_though_processed_late
* forged frames creeping a shaft / drum reference by just under its resolution, many per SYNC
  -> taken, but the reference stays the interval's first value (at most the resolution per
     interval in total); forged walks of either reference bounded as before
  -> test_canopen_policy_stamps.py
     ::test_within_one_sync_interval_the_reference_moves_at_most_its_resolution
  -> test_canopen_policy_stamps.py
     ::test_a_forged_walk_is_bounded_as_without_stamps
* drum turning near max_speed while the bridge holds safe pretension
  -> the target follows the last plausible drum; the force stays in [f_min, f_max]
  -> test_faults_canopen_limits.py
     ::test_safe_pretension_keeps_the_force_window_while_the_drum_turns_fast
  -> test_faults_canopen_limits.py
     ::test_safe_pretension_without_a_feedback_fault_follows_the_drum_at_max_speed
* plausible-looking drum frames while a feedback fault is latched (readings in doubt)
  -> followed inside the force window, one step a cycle at most (a held target let the true
     force run away while the drum turned); forged ones drag the shaft as far (accepted)
  -> test_faults_canopen_limits.py
     ::test_drum_frames_during_a_feedback_fault_are_followed_inside_the_window
  -> test_faults_canopen_limits.py
     ::test_a_shaft_fault_while_the_drum_turns_keeps_the_force_window
  -> test_faults_canopen_limits.py
     ::test_the_bridge_latches_refused_and_stale_readings_as_feedback_faults
* drum reference credited many SYNC periods at once; a burst of answers processed late
  -> the force window follows the reference at one max_speed step a cycle; the force at it
     stays in [f_min, f_max]
  -> test_faults_canopen_limits.py
     ::test_a_drum_reference_credited_many_periods_at_once_is_reached_at_max_speed
  -> test_faults_canopen_limits.py
     ::test_a_burst_of_answers_processed_late_moves_the_window_one_step_a_cycle
* drum reference staying ahead of what the window (a rate-limited target) can follow: a walk
  creeping beyond max_speed within the resolution
  -> feedback fault latched after the feedback timeout ("faster than the drive can"), once;
     an honest drum at max_speed with lost samples raises none
  -> test_faults_canopen_limits.py
     ::test_a_drum_walk_creeping_beyond_max_speed_is_a_feedback_fault
  -> test_faults_canopen_limits.py
     ::test_an_honest_drum_at_max_speed_with_lost_samples_raises_no_lag_fault
* cycle thread held up for several periods
  -> missed cycles skipped (overrun counted), never sent back to back
  -> test_faults_canopen_limits.py
     ::test_the_cycle_does_not_send_missed_cycles_back_to_back
* cycle held up between its targets and its SYNC (lock, GIL)
  -> the next SYNC one period after the late one's send time, never two back to back
  -> test_faults_canopen_limits.py
     ::test_a_cycle_held_up_before_its_sync_sends_the_next_one_a_period_later
* command of 1e306 rad (finite, infinite in counts)
  -> refused as bad input: safe pretension on every winch, no exception
  -> test_canopen_policy.py
     ::test_a_bad_command_is_refused_and_sends_every_winch_to_safe_pretension
* drum TPDO forged before the drive is started
  -> judged against the drum read by SDO at bring-up: refused, fault latched
  -> test_faults_canopen.py
     ::test_drum_tpdo_forged_before_nmt_start_is_not_the_reference
* target beyond the INTEGER32 range of 0x607A
  -> target saturates at the range end; cycle runs
  -> test_faults_canopen.py
     ::test_target_saturates_at_the_32_bit_range_of_the_target_position
* command asking for 810 N (f_max 50 N)
  -> clamped into the force window, rate-limited
  -> test_faults_canopen.py
     ::test_command_outside_the_force_window_is_clamped_and_rate_limited
* flood of EMCY error resets after a real fault
  -> first report of the latched fault survives; repeats reported once with a count
  -> test_faults_canopen.py
     ::test_latched_fault_report_survives_a_flood_of_error_resets
* stop() from another thread during start()
  -> start() raises BringUpCancelled, stop() wins
  -> test_faults_canopen.py
     ::test_stop_during_start_wins
* drive FAULT / EMCY
  -> every winch to safe pretension, reported
  -> test_canopen_bridge.py
     ::test_drive_fault_is_reported_and_sends_every_winch_to_safe_pretension
* lost heartbeat
  -> detected within the timeout, safe pretension
  -> test_canopen_bridge.py
     ::test_lost_heartbeat_is_detected_within_the_timeout
* transmit / receive failure, bus shut down
  -> reported, safe pretension, no crash
  -> test_canopen_bridge.py
     ::test_receive_failure_is_reported_and_answered_with_safe_pretension
  -> test_canopen_bridge.py
     ::test_transmit_failure_is_reported_and_survived
  -> test_canopen_bridge.py
     ::test_bus_shut_down_under_the_bridge_is_reported_without_crash
* non-finite command; stale commands
  -> rejected / safe pretension on every winch
  -> test_canopen_bridge.py
     ::test_non_finite_command_is_rejected_with_safe_pretension
  -> test_canopen_bridge.py
     ::test_stale_commands_send_every_winch_to_safe_pretension
* force or drum source on controlword/statusword
  -> start-up error naming the key
  -> test_faults_canopen.py
     ::test_a_signal_pointed_at_the_drives_control_or_state_objects_is_refused
* can.<winch>.safe_pretension 500 N (f_max 50 N)
  -> start-up error naming the key
  -> test_faults_canopen.py
     ::test_force_settings_outside_the_rig_bounds_name_their_key
* a drive's link on a TCP CAN bus cut (the rig emulator's socketcand bus)
  -> heartbeat lost and stale feedback latched; safe pretension on every winch
  -> test_rig_can_bus.py
     ::test_a_cut_drive_link_latches_a_fault_and_holds_safe_pretension
* malformed slcan / socketcand lines, garbage bytes on the adapter's socket
  -> refused, counted, skipped; never a crash
  -> test_rig_can_bus.py
     ::test_malformed_slcan_frames_are_refused
  -> test_rig_can_bus.py
     ::test_garbage_on_the_socket_is_counted_and_skipped_never_a_crash
* can.channel / can.bitrate / can.socketcand.* malformed; the TCP adapter unreachable
  -> start-up error naming the key (after can.connect_timeout of retries)
  -> test_rig_can_bus.py
     ::test_bridge_channel_configuration_fails_at_start_up_naming_the_key
  -> test_rig_can_bus.py
     ::test_an_unreachable_adapter_fails_naming_the_key_after_the_connect_timeout
* malformed bytes on a loop topic (the CDR codecs of reathm_common.wire), fuzzed
  -> refused with the reason (WireError, counted), never decoded into a command, never a
     crash (the input goes stale)
  -> test_common_wire.py
     ::test_bad_bytes_are_refused_with_a_reason
  -> test_common_wire.py
     ::test_fuzzed_bytes_give_a_message_or_a_wire_error_never_anything_else

* the bridge's cycles slowed (a loaded machine, slots skipped)
  -> its heartbeat keeps time: the drives' consumers never miss it
  -> test_faults_canopen_limits.py
     ::test_the_bridge_heartbeat_keeps_time_when_the_cycles_are_slow
* the bridge's process or host stalled past the heartbeat and feedback timeouts (0.4 s seen
  in the rig rehearsal, bridge and emulated drives on one 2-core host)
  -> no drive blamed for silence the bridge did not watch (its own hold-up left out), one
     WARN; a drive silent before the stall is still found on the silence watched
  -> test_supervision_hold_ups.py
     ::test_a_bridge_held_up_past_its_timeouts_blames_no_drive
  -> test_supervision_hold_ups.py
     ::test_a_drive_that_went_silent_before_the_bridge_was_held_up_is_still_found
* an emulated drive's process stalled with its master (the whole host)
  -> no EMCY 0x8130 for the stall; a master silent while the drive watched is still lost
  -> test_supervision_hold_ups.py
     ::test_an_emulated_drive_held_up_with_its_master_does_not_fault
  -> test_supervision_hold_ups.py
     ::test_a_master_that_went_silent_before_the_drive_was_held_up_is_still_lost

**Winch controller (WinchForceController, supervisor)**

* f_c stamped 1e6 s in the future
  -> rejected, safe pretension; staleness still detected afterwards
  -> test_faults_controller.py
     ::test_target_stamped_far_in_the_future_is_rejected_and_staleness_still_detected
* winch state stamped in the future
  -> rejected; later good states accepted
  -> test_faults_controller.py
     ::test_winch_state_stamped_in_the_future_is_rejected_and_later_states_are_accepted
* state fresh by stamp but received long ago
  -> stale: safe pretension
  -> test_faults_controller.py
     ::test_winch_state_freshness_is_judged_by_receipt_time
* command(nan / inf, ...)
  -> no exception; safe pretension, reported
  -> test_faults_controller.py
     ::test_command_with_a_bad_time_holds_the_safe_pretension_and_never_raises
* any non-finite input to observe()
  -> rejected, safe pretension, reported
  -> test_faults_controller.py
     ::test_observe_rejects_every_bad_input_without_raising
* single +100 rad drum glitch, force reads 8 N
  -> feedback fault; hold from last plausible drum
  -> test_faults_controller.py
     ::test_single_drum_encoder_glitch_is_a_reported_feedback_fault
* fuzzed controller input (3000 cycles)
  -> never raises; every command in bounds
  -> test_faults_controller.py
     ::test_fuzzed_input_never_raises_and_every_command_is_bounded
* non-finite or stale state / f_c, e-stop
  -> safe pretension until fresh and finite
  -> test_winch_supervisor.py
     ::test_non_finite_state_forces_safe_mode_until_fresh_and_finite
  -> test_winch_supervisor.py
     ::test_stale_state_and_stale_target_are_reported
  -> test_winch_supervisor.py
     ::test_non_finite_target_and_estop

**Force allocation**

* W entries of 1e90-1e300
  -> never "feasible" / "converged" with a residual beyond the wrench's scale
  -> test_faults_allocation.py
     ::test_huge_structure_matrices_never_claim_a_wrench_they_miss
* force range narrower than float spacing allows
  -> refused at start-up with the minimum width
  -> test_faults_allocation.py
     ::test_narrow_rig_bounds_fail_at_start_up_naming_the_key_and_the_minimum
* narrowest accepted range
  -> no force equals a bound
  -> test_faults_allocation.py
     ::test_no_returned_force_ever_equals_a_bound_at_the_narrowest_range
* infeasible w_ref
  -> slack: bounded forces, least weighted error
  -> test_allocation_slack.py
     ::test_infeasible_reference_gives_bounded_forces_and_the_smallest_weighted_error

**Configuration and command-line tools**

* rig.safe_pretension 500 N (f_max 50 N)
  -> start-up error naming the key
  -> test_faults_config.py
     ::test_a_safe_pretension_above_f_max_is_refused
* sim.initial_pretension outside the bounds
  -> start-up error naming the key
  -> test_faults_config.py
     ::test_an_initial_pretension_outside_the_bounds_is_refused
* scenario target force outside the bounds
  -> refused before the run (exit 2)
  -> test_faults_cli.py
     ::test_cosim_refuses_a_target_force_outside_the_bounds_instead_of_reporting_mae
* phase shorter than MAE* needs; warm-up > run
  -> start-up error naming the key
  -> test_faults_config.py
     ::test_a_phase_shorter_than_the_mae_filter_needs_is_refused
  -> test_faults_config.py
     ::test_a_warmup_longer_than_the_run_is_refused
* control_period 2.0
  -> start-up error naming the key
  -> test_faults_config.py
     ::test_a_control_period_outside_its_range_is_refused
* sizes that run for hours or exhaust memory
  -> start-up error naming the key
  -> test_faults_config.py
     ::test_scenario_sizes_that_would_run_for_hours_are_refused
  -> test_faults_config.py
     ::test_placement_sizes_that_would_run_for_hours_are_refused
* load_reference.horizon 1e9; allocation.tolerance
  -> start-up error naming the key
  -> test_faults_config.py
     ::test_load_reference_settings_out_of_range_are_refused
* 1e300; sim.mocap.rate 1e-9
  -> test_faults_config.py
     ::test_allocation_settings_out_of_range_are_refused
  -> test_faults_config.py
     ::test_simulator_rates_and_delays_out_of_range_are_refused
* parameter file: a list, recursive alias, directory,
  -> one line naming the file, exit 2
  -> test_faults_cli.py
     ::test_the_parameter_loader_names_the_file
* binary
  -> test_faults_cli.py
     ::test_no_traceback_from_the_real_entry_points
* reathm-cosim --out missing / a directory
  -> exit 2 before the simulation
  -> test_faults_cli.py
     ::test_cosim_checks_out_before_the_simulation
* write fails part-way
  -> previous result kept, no truncated file
  -> test_faults_cli.py
     ::test_cosim_keeps_the_previous_result_when_the_write_fails
* placement JSON cannot be written
  -> no PNGs left behind
  -> test_faults_cli.py
     ::test_placement_leaves_no_plots_when_the_json_cannot_be_written

**The DDS graph (real nodes)**

* malformed config
  -> node exits 2 at start-up naming the key
  -> test_graph_safety.py
     ::test_malformed_config_fails_at_start_up_naming_the_key
* bad or stale input to winch_controller
  -> safe pretension, /diagnostics, recovery
  -> test_graph_safety.py
     ::test_winch_controller_holds_safe_pretension_on_bad_or_stale_input
* non-finite pose / wrench
  -> rejected, reported on /diagnostics
  -> test_graph_safety.py
     ::test_non_finite_pose_and_wrench_are_rejected_and_reported
* rig rehearsal: the positioning computer's link down, then back; a drive's CAN link cut
  -> safe pretension within f_c's stale timeout, reconnect and recovery by itself; the
     bridge reports the drive, holds safe pretension, keeps the fault latched; forces in bounds
  -> test_graph_rig_rehearsal.py
     ::test_rehearsal_closes_the_loop_and_rides_out_a_lost_qtm_and_a_cut_drive
* the numerical computer's link cut for 2 s (DDS across network namespaces)
  -> safe pretension within the stale timeout, forces in bounds, the loop back by itself,
     the bag holds the whole episode
  -> test_lab_hosts_graph.py
     ::test_a_cut_link_safe_pretension_bounds_recovery_and_the_whole_episode
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REFERENCE = re.compile(r"(test_[a-z0-9_]+\.py)\s*::(test_[a-z0-9_]+)")


def _rows() -> list[tuple[str, str]]:
    return REFERENCE.findall(__doc__)


def _test_functions(file: Path) -> set[str]:
    return {node.name for node in ast.parse(file.read_text()).body
            if isinstance(node, ast.FunctionDef) and node.name.startswith("test_")}


def test_the_matrix_covers_every_layer():
    files = {file for file, _ in _rows()}
    assert len(_rows()) >= 40
    for layer in ("test_faults_canopen.py", "test_faults_canopen_fuzz.py",
                  "test_faults_controller.py", "test_faults_allocation.py",
                  "test_faults_config.py", "test_faults_cli.py", "test_graph_safety.py"):
        assert layer in files


@pytest.mark.parametrize("file, name", _rows())
def test_every_row_names_a_test_that_exists(file, name):
    path = HERE / file
    assert path.is_file(), f"{file} named by the fault matrix does not exist"
    assert name in _test_functions(path), f"{file} has no {name}"
