"""The J-3 claims on the co-simulated 1-DOF rig, from the scenario files with shortened runs.

The full-length runs go through ``reathm-cosim`` (their figures land in the JSON result); here
every scenario is shortened so the whole module stays within a few tens of seconds.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from reathm_sim.cosim import load_scenario_parameters, main, run_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"


def _params(name: str, **overrides):
    params = load_scenario_parameters(SCENARIOS / name)
    params.update(overrides)
    return params


def _phase_maes(run):
    return [phase["mae_star"] for phase in run["phases"]]


def test_test9_mae_falls_from_7_to_17_to_21_by_more_than_3():
    params = _params("test_09_controller_comparison.yaml",
                     **{"cosim.main.phase_durations": [30.0, 30.0, 30.0],
                        "cosim.settle_time": 10.0})
    result = run_scenario(params)
    feedforward, predictive, model_correcting = _phase_maes(result["runs"][0])
    assert feedforward > predictive > model_correcting
    assert feedforward / model_correcting >= 3.0
    assert all(check["passed"] for check in result["checks"])


def test_sweep_mae_falls_per_period_for_the_three_controllers():
    """Tests 6/10/11 over a shortened sweep (T_2 = 6, 3, 1.5, 1 s, three periods each)."""
    params = _params("test_06_10_11_sweep.yaml",
                     **{"cosim.trajectory.periods": [6.0, 3.0, 1.5, 1.0],
                        "cosim.trajectory.steps": 4,
                        "cosim.trajectory.cycles_per_period": 3,
                        "cosim.trajectory.ramp_time": 6.0,
                        "cosim.warmup": 18.0, "cosim.settle_time": 18.0})
    result = run_scenario(params)
    per_period = {run["phases"][0]["controller"]: [entry["mae_star"]
                                                   for entry in run["per_period"]]
                  for run in result["runs"]}
    assert len(per_period["feedforward"]) >= 3
    for ff, pr, mc in zip(per_period["feedforward"], per_period["predictive"],
                          per_period["model_correcting"]):
        assert ff > pr > mc


def test_remark1_added_delay_raises_the_error_amplitude_by_tau_speed_k():
    params = _params("test_05_remark1_delay.yaml",
                     **{"cosim.added_delay_times": [0.0, 28.0],
                        "cosim.added_delay_values": [0.0, 0.005],
                        "cosim.main.phase_durations": [48.0], "cosim.settle_time": 4.0})
    result = run_scenario(params)
    base, delayed = result["runs"][0]["remark_1"]
    assert base["drum_speed_amplitude"] == pytest.approx(1.36, rel=0.05)
    predicted = 0.005 * delayed["drum_speed_amplitude"] * delayed["spring_stiffness"]
    assert predicted == pytest.approx(0.056, rel=0.05)                   # J-3 Test 5
    assert delayed["observed_increase"] == pytest.approx(predicted, rel=0.2)


def test_adaptive_tau_pred_settles_within_1_5_ms_of_the_plant_delay():
    params = _params("test_07_adaptive_delay.yaml",
                     **{"cosim.main.phase_durations": [20.0, 100.0],
                        "winch_controller.prediction.adaptation_gain": 2.0e-2})
    result = run_scenario(params)
    horizon = result["runs"][0]["timeline"]["prediction_horizon"][-1]
    assert horizon == pytest.approx(result["delays"]["effective_delay"], abs=0.0015)
    fixed, adaptive = _phase_maes(result["runs"][0])
    assert adaptive < 0.6 * fixed


def test_online_spring_estimate_recovers_the_force_error_after_a_drift():
    params = _params("test_01_spring_drift.yaml",
                     **{"one_dof_rig.drift.start": 100.0, "one_dof_rig.drift.end": 130.0,
                        "cosim.adaptive.phase_durations": [230.0],
                        "cosim.offline.phase_durations": [230.0]})
    result = run_scenario(params)
    adaptive, offline = result["runs"]
    assert (adaptive["drift_recovery"]["peak_mae"]
            > 3.0 * adaptive["drift_recovery"]["baseline_mae"])
    assert adaptive["drift_recovery"]["recovery_time"] is not None
    assert adaptive["drift_recovery"]["recovery_time"] <= 60.0
    assert offline["drift_recovery"]["recovery_time"] is None
    final = adaptive["timeline"]
    assert final["spring_stiffness"][-1] == pytest.approx(final["true_spring_stiffness"][-1],
                                                          rel=0.01)


def test_test12_model_correcting_error_stays_within_0_2_n():
    params = _params("test_12_moving_variable_force.yaml",
                     **{"cosim.trajectory.steps": 5,           # T_2 = 10, 7.75, 5.5, 3.25, 1 s
                        "cosim.target_force.start_time": 40.0,
                        "cosim.main.phase_durations": [40.0, 50.0]})
    result = run_scenario(params)
    phase = result["runs"][0]["phases"][1]
    assert phase["max_abs_error"] <= 0.2
    # Safe only while starting: recovery_time (0.05 s) of good input before the first command.
    assert result["runs"][0]["safe_mode_cycles"] <= 11


def test_cli_writes_the_json_result(tmp_path):
    scenario = tmp_path / "short.yaml"
    rig_file = (SCENARIOS.parent / "rigs" / "one_dof_rig.yaml").resolve()
    scenario.write_text(f"""/**:
  ros__parameters:
    cosim:
      name: short
      rig_file: {rig_file}
      seed: 3
      trajectory: {{amplitude: 2.0944, periods: [4.0], ramp_time: 4.0}}
      warmup: 4.0
      settle_time: 4.0
      main:
        phase_controllers: [feedforward, predictive, model_correcting]
        phase_durations: [16.0, 16.0, 16.0]
        spring_estimator_mode: offline
    winch_controller:
      prediction: {{horizon: 0.021}}
""")
    out = tmp_path / "result.json"
    assert main([str(scenario), "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["scenario"] == "short"
    assert [phase["controller"] for phase in result["runs"][0]["phases"]] == \
        ["feedforward", "predictive", "model_correcting"]
    assert all(check["passed"] for check in result["checks"])
    bad = tmp_path / "bad.yaml"
    bad.write_text(scenario.read_text().replace("[feedforward, predictive", "[feedforward, pid"))
    assert main([str(bad), "--out", str(tmp_path / "bad.json")]) == 2
