"""Force tracking from a run record (reathm_bringup.tracking) on synthetic runs with known
answers: a force lagging a harmonic f_c by a delay d has J-3 eq. (6) MAE* = (2/pi) A omega d;
phases follow the controller name, safe mode and drive faults are left out, the windows are
the scenario's, and the CAN bridge's diagnostics are summarised."""
from __future__ import annotations

import math

import numpy as np
import pytest

from reathm_bringup.bagdata import DiagnosticRecord, RunRecord, Series
from reathm_bringup.report import headline, summarise_run
from reathm_bringup.tracking import analyse_tracking, can_facts, tracking_headline, tracking_trace
from reathm_common.params import load_parameter_files

from conftest import REPO

EPOCH = 1_800_000_000.0
PERIOD = 0.005
MEAN, AMPLITUDE, T_C = 9.0, 7.0, 10.0       # f_c = 9 + 7 sin(2 pi t / 10), J-3 Table 2b
OMEGA = 2 * math.pi / T_C
DELAYS = {"feedforward": 0.020, "predictive": 0.005}   # s, lag of the force behind f_c
SWITCH = 30.0                                          # s, (7) -> (17)
DURATION = 60.0
BIAS = 0.05                                            # N, load cell bias (eq. 2.8)


def target(t):
    return MEAN + AMPLITUDE * np.sin(OMEGA * t)


def synthetic_run(safe_block=(), fault_block=(), start_offset=0.5, params=None) -> RunRecord:
    """States from 0.5 s before the profile start; the force lags f_c by the phase's delay."""
    rng = np.random.default_rng(12)
    t = np.arange(-start_offset, DURATION, PERIOD)
    delay = np.where(t < SWITCH, DELAYS["feedforward"], DELAYS["predictive"])
    force = target(t - delay) + BIAS + rng.normal(0.0, 0.03, t.size)
    fault = np.zeros(t.size, bool)
    if fault_block:
        inside = (t >= fault_block[0]) & (t < fault_block[1])
        fault[inside] = True
        force[inside] = 4.0               # the bridge holds safe pretension
    safe = np.zeros(t.size, bool)
    if safe_block:
        inside = (t >= safe_block[0]) & (t < safe_block[1])
        safe[inside] = True
        force[inside] = 4.0
    names = np.where(t < SWITCH, "feedforward", "predictive")
    names[t < 0.0] = "model_correcting"   # configured before the profile's first switch
    stamps = EPOCH + t
    state = Series(log_time=stamps + 0.001, stamp=stamps,
                   values={"force": force, "fault": fault, "drum_angle": np.zeros(t.size)})
    controller = Series(log_time=stamps + 0.002, stamp=stamps,
                        values={"target_force": np.where(t < 0.0, np.nan, target(t)),
                                "safe_mode": safe | (t < 0.0), "controller": names,
                                "measured_force": force})
    f_c = Series(log_time=stamps[t >= 0] + 0.001, stamp=stamps[t >= 0],
                 values={"forces": target(t[t >= 0])[:, None],
                         "cable_names": np.full((int(np.sum(t >= 0)), 1), "winch_1")})
    diagnostics = [DiagnosticRecord(EPOCH, "force_profile: target force profile", 0,
                                    "phase 0: feedforward", {"profile_start": f"{EPOCH:.6f}"})]
    return RunRecord(parameters=params if params is not None else {},
                     topics={"/reathm/winch/winch_1/state": state,
                             "/reathm/winch/winch_1/controller": controller,
                             "/reathm/cables/target": f_c},
                     diagnostics=diagnostics)


def expected_mae_star(delay: float) -> float:
    """mean |e - b_0| of e = f_c(t - d) - f_c(t) ~ -A omega d cos(omega t): (2/pi) A omega d."""
    return 2.0 / math.pi * AMPLITUDE * OMEGA * delay


def test_mae_star_per_controller_phase_matches_the_delay():
    tracking = analyse_tracking(synthetic_run(), warmup=5.0, settle_time=5.0)
    entry = tracking["winches"]["winch_1"]
    phases = [phase for phase in entry["phases"] if phase["samples"]]
    assert [phase["controller"] for phase in phases] == ["feedforward", "predictive"]
    feedforward, predictive = phases
    assert feedforward["start"] == pytest.approx(0.0)
    assert predictive["start"] == pytest.approx(SWITCH, abs=PERIOD)
    assert feedforward["mae_star"] == pytest.approx(expected_mae_star(0.020), rel=0.1)
    assert predictive["mae_star"] == pytest.approx(expected_mae_star(0.005), rel=0.25)
    assert feedforward["bias"] == pytest.approx(BIAS, abs=0.01)
    assert feedforward["max_abs_error"] == pytest.approx(AMPLITUDE * OMEGA * 0.020 + BIAS, rel=0.2)
    # Windows: from warm-up (5 s) in phase 0, from switch + settle (5 s) in phase 1.
    assert feedforward["samples"] == pytest.approx((SWITCH - 5.0) / PERIOD, abs=2)
    assert predictive["samples"] == pytest.approx((DURATION - SWITCH - 5.0) / PERIOD, abs=2)
    assert entry["state_rate"] == pytest.approx(1.0 / PERIOD, rel=1e-6)
    assert entry["safe_mode_fraction"] == 0.0 and entry["drive_fault_fraction"] == 0.0
    assert tracking["start_time"] == pytest.approx(EPOCH)


def test_safe_mode_and_drive_faults_are_left_out_and_reported():
    record = synthetic_run(safe_block=(10.0, 12.0), fault_block=(40.0, 43.0))
    entry = analyse_tracking(record, warmup=5.0, settle_time=5.0)["winches"]["winch_1"]
    feedforward, predictive = [phase for phase in entry["phases"] if phase["samples"]]
    assert feedforward["mae_star"] == pytest.approx(expected_mae_star(0.020), rel=0.1)
    assert predictive["mae_star"] == pytest.approx(expected_mae_star(0.005), rel=0.25)
    assert entry["safe_mode_fraction"] == pytest.approx(2.0 / 55.0, abs=0.002)   # and f' near it
    assert entry["drive_fault_fraction"] == pytest.approx(3.0 / 55.0, abs=0.002)


def test_the_scenarios_windows_are_the_default():
    params = {"cosim.name": "demo", "cosim.warmup": 8.0, "cosim.settle_time": 12.0}
    entry = analyse_tracking(synthetic_run(params=params))["winches"]["winch_1"]
    feedforward, predictive = [phase for phase in entry["phases"] if phase["samples"]]
    assert feedforward["samples"] == pytest.approx((SWITCH - 12.0) / PERIOD, abs=2)
    assert predictive["samples"] == pytest.approx((DURATION - SWITCH - 12.0) / PERIOD, abs=2)


def test_trace_resamples_onto_the_state_grid_and_filters_at_10_hz():
    record = synthetic_run()
    trace = tracking_trace(record, "winch_1")
    assert trace.sample_period == pytest.approx(PERIOD, rel=1e-4)   # epoch stamps: ~0.2 us
    # The 10 Hz low-pass removes most of the 0.03 N load-cell noise and keeps the 0.1 Hz f_c.
    steady = (trace.time - EPOCH > 5.0) & (trace.time - EPOCH < SWITCH)
    residual = trace.filtered_force[steady] - target(trace.time[steady] - EPOCH - 0.020) - BIAS
    assert np.std(residual) < 0.015
    assert np.std(trace.measured_force[steady] - trace.filtered_force[steady]) > 0.02
    with pytest.raises(ValueError, match="too few"):
        short = synthetic_run()
        short.topics["/reathm/winch/winch_1/state"] = Series(
            np.arange(5.0), np.arange(5.0), {"force": np.ones(5)})
        tracking_trace(short, "winch_1")


def bridge_diagnostics() -> list[DiagnosticRecord]:
    bus = "canopen_bridge: CAN bus virtual demo (emulated drives)"
    drive = "canopen_bridge: winch winch_1 drive"
    return [
        DiagnosticRecord(EPOCH, bus, 0, "1 drives OPERATION ENABLED", {
            "sync_cycles": "100", "sync_overruns": "0", "sync_period_ms": "5.000",
            "bus_error": ""}),
        DiagnosticRecord(EPOCH + 1, drive, 2, "EMCY 0x2310 (current) from winch_1 drive (node 1)",
                         {"cia402_state": "FAULT", "nmt_state": "OPERATIONAL"}),
        DiagnosticRecord(EPOCH + 60, bus, 0, "recovered", {
            "sync_cycles": "12000", "sync_overruns": "3", "sync_period_ms": "5.000",
            "bus_error": ""}),
        DiagnosticRecord(EPOCH + 60, drive, 0, "OPERATION ENABLED, following commands", {
            "cia402_state": "OPERATION ENABLED", "nmt_state": "OPERATIONAL",
            "state_age_median_ms": "4.6", "state_age_p99_ms": "4.9", "states_published": "11990"}),
    ]


def test_can_facts_from_the_bridge_diagnostics():
    record = synthetic_run()
    assert can_facts(record) is None
    record.diagnostics += bridge_diagnostics()
    facts = can_facts(record)
    assert facts["sync_cycles"] == 12000 and facts["sync_overruns"] == 3
    assert facts["sync_period_ms"] == 5.0
    (drive,) = facts["drives"].values()
    assert drive["cia402_state"] == "OPERATION ENABLED" and drive["state_age_median_ms"] == "4.6"
    assert facts["errors"] == ["canopen_bridge: winch winch_1 drive: EMCY 0x2310 (current) from "
                               "winch_1 drive (node 1)"]
    lines = tracking_headline(analyse_tracking(record, warmup=5.0, settle_time=5.0))
    assert any(line.startswith("CAN: 12000 SYNC cycles of 5 ms, 3 overruns") and
               "1 error(s)" in line for line in lines)


def test_report_has_a_tracking_section_and_headline():
    params = load_parameter_files([REPO / "config/rigs/one_dof_rig.yaml",
                                   REPO / "config/scenarios/demo_can_harmonic_force.yaml"])
    record = synthetic_run(params=params)
    record.diagnostics += bridge_diagnostics()
    summary = summarise_run(record)
    tracking = summary["tracking"]
    assert tracking["warmup"] == 5.0 and tracking["settle_time"] == 5.0   # the scenario's
    assert "winch_1" in tracking["winches"] and tracking["can"]["sync_cycles"] == 12000
    lines = headline(summary)
    assert any(line.startswith("force tracking winch_1 [feedforward, 0-30 s]: MAE* ")
               for line in lines)
    assert any(line.startswith("force tracking winch_1 [predictive, 30-60 s]") for line in lines)
