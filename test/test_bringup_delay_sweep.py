"""The delay-sweep study (reathm_bringup.delay_sweep): C-2 eq. (12), D_induced = -K tau, on
the simulated barge, in-process. With ideal actuators (the force delay alone) the damping
falls by K per second of added delay in surge (k_x = 16 N/m) and sway (k_y = 30 N/m), and the
intercept implies the inherent delay the stamps measure."""
import json

import pytest

from conftest import REPO
from reathm_bringup.graph import load_graph
from reathm_bringup.delay_sweep import (
    SECTION, _point, fit_damping_line, main, run_overrides, run_sweep, summarise_case,
    sweep_plan_from_params,
)
from reathm_common.params import ParameterError, load_parameter_file

STUDY = REPO / "config/studies/delay_sweep.yaml"


def study_params(**changes):
    params = load_parameter_file(STUDY, SECTION)
    params.update(changes)
    return params


def test_the_shipped_study_is_c2s():
    plan = sweep_plan_from_params(study_params(), STUDY.parent)
    assert plan.added_delays == (0.0, 0.005, 0.010, 0.015, 0.020, 0.025)   # 0-5 samples
    assert plan.cases == ("surge", "sway") and plan.variants == ("ideal", "winches")
    overrides = run_overrides(plan, "sway", "winches", 0.01)
    assert overrides["load_reference.horizon"] == 0.0          # no delay compensation
    assert overrides["load_reference.horizon_from_stamps.enabled"] is False
    assert overrides["load_reference.added_delay"] == 0.01
    assert overrides["sim.initial_pose"] == [0.0, 0.15, 0.0]
    assert overrides["winch_controller.controller"] == "feedforward"
    assert run_overrides(plan, "surge", "ideal", 0.0)["sim.actuators"] == "ideal"


@pytest.mark.parametrize("changes, key", [
    ({"delay_sweep.cases": ["surge", "heave"]}, "delay_sweep.cases"),
    ({"delay_sweep.variants": ["ideal", "winch"]}, "delay_sweep.variants"),
    ({"delay_sweep.added_delays": [0.01, 0.01]}, "delay_sweep.added_delays"),
    ({"delay_sweep.added_delays": [0.0, 0.5]}, "delay_sweep.added_delays"),
    ({"delay_sweep.duration": 1e9}, "delay_sweep.duration"),
    ({"delay_sweep.initial_pose.sway": [0.1, 0.0, 0.0]}, "delay_sweep.initial_pose.sway"),
    ({"delay_sweep.graphs.ideal": "missing.yaml"}, "delay_sweep.graphs.ideal"),
    ({"delay_sweep.duraton": 30.0}, "delay_sweep.duraton"),
])
def test_a_bad_study_names_the_key(changes, key):
    with pytest.raises(ParameterError, match=key.replace(".", r"\.")) as raised:
        sweep_plan_from_params(study_params(**changes), STUDY.parent)
    if key == "delay_sweep.duraton":
        assert "delay_sweep.duration" in str(raised.value)      # the closest known key


def test_the_cli_stops_on_a_bad_study_with_exit_2_before_running(tmp_path, capsys):
    bad = tmp_path / "study.yaml"
    bad.write_text(STUDY.read_text().replace("cases: [surge, sway]", "cases: [surge, roll]")
                   .replace("../graphs/", f"{REPO}/config/graphs/"))
    assert main([str(bad), "--out", str(tmp_path / "out"), "--transport", "in-process"]) == 2
    assert "delay_sweep.cases" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_line_fit():
    slope, intercept = fit_damping_line([0.0, 0.01, 0.02], [1.5, 1.34, 1.18])
    assert slope == pytest.approx(-16.0) and intercept == pytest.approx(1.5)


def test_ideal_actuators_lose_k_of_damping_per_second_of_delay(tmp_path):
    """C-2 eq. (12) in surge and sway (must show: the slope within 15 % of -K), and the
    intercept-implied inherent delay within 3 ms of the stamps' (pose acquisition -> f_c at
    the actuators: in-process, the mocap's delay and the configured pipeline delay)."""
    graph = load_graph(REPO / "config/graphs/barge_ideal_actuators.yaml", []).parameters()
    configured_delay = graph["sim.mocap.delay"] + graph["in_process.pipeline_delay"]
    params = study_params(**{"delay_sweep.added_delays": [0.0, 0.015],
                             "delay_sweep.duration": 20.0,
                             "delay_sweep.variants": ["ideal"]})
    plan = sweep_plan_from_params(params, STUDY.parent)
    result = run_sweep(plan, tmp_path, ["in-process"], domain_id=0, progress=lambda _: None)
    json.dumps(result)                                          # JSON-ready
    for case, stiffness in (("surge", 16.0), ("sway", 30.0)):
        entry = result["transports"]["in-process"]["ideal"][case]
        assert entry["theory_slope"] == -stiffness
        assert entry["slope"] == pytest.approx(-stiffness, rel=0.15), entry
        assert entry["stamp_measured_delay"] == pytest.approx(configured_delay, abs=0.001)
        assert entry["intercept_implied_delay"] == pytest.approx(
            entry["stamp_measured_delay"], abs=0.003), entry
        assert all(point["twin_damping"] == pytest.approx(entry["twin_damping"], rel=1e-3)
                   for point in entry["points"])


def test_a_dds_run_that_missed_its_timing_is_left_out_of_the_fit():
    """A graph that fell behind real time (winch states at 153 of 200 Hz, safe pretension:
    seen on a loaded machine, damping 17 N s/m against 9.5) gives no figure of the loop."""
    def summary(damping, state_rate, safe):
        return {"transport": "dds",
                "decay": {"hybrid": {"damping": damping, "period": 6.3},
                          "ideal": {"damping": 1.6, "period": 6.3}},
                "latency": {"cable_target": {"median_ms": 16.4}},
                "tracking": {"winches": {"winch_1": {"state_rate": state_rate,
                                                     "sample_period": 0.005}}},
                "safe_mode_commands_during_run": {"/reathm/winch/winch_1/command": safe}}
    points = [_point(summary(1.33, 200.0, 0), 0.0), _point(summary(1.17, 199.9, 0), 0.01),
              _point(summary(17.2, 153.2, 67), 0.025)]
    assert "missed its timing" in points[2]["error"] and "damping" not in points[2]
    entry = summarise_case(points, 16.0)
    assert entry["slope"] == pytest.approx(-16.0) and len(entry["left_out"]) == 1
    assert entry["stamp_measured_delay"] == pytest.approx(0.0164)
