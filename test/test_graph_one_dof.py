"""J-3 Test 9 through the real-time DDS graph (config/graphs/one_dof_test_09.yaml, shortened):
one_dof_sim, winch_controller and force_profile as processes (loopback, own domain), recorded
with reathm-launch --record. From the bag: force tracking works (J-3 eq. 6 MAE* small, no safe
mode), the controller was switched (7) -> (17) -> (21) at run time and the error falls at each
switch, and the figures match reathm-cosim's for the same shortened scenario."""
from __future__ import annotations


import numpy as np
import pytest

from conftest import lease_domain, require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from reathm_bringup.bagdata import read_run
from reathm_bringup.report import summarise_run
from reathm_bringup.tracking import analyse_tracking
from reathm_sim.cosim import load_scenario_parameters, run_scenario

from conftest import REPO, write_parameter_file
from graph_support import run_graph

pytestmark = pytest.mark.ros

DOMAIN_ID = lease_domain()
PHASE = 12.0     # s per controller phase: three periods of the T_2 = 4 s trajectory
SETTLE = 4.0     # s, so that each phase is measured over two whole periods
# A scheduling hiccup of this shared 2-core computer can make a few winch states stale: the
# supervisor then rightly holds the safe pretension for some cycles, and the force coming
# back from it disturbs the adaptive horizon (eq. 20) for a few seconds. The comparisons
# below are about normal operation, so they leave RECOVERY seconds after such an episode out.
RECOVERY = 5.0
SHORT = {"cosim": {"trajectory": {"ramp_time": 2.0}, "warmup": SETTLE, "settle_time": SETTLE,
                   "main": {"phase_durations": [PHASE, PHASE, PHASE]}}}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("one_dof")
    short = write_parameter_file(tmp / "short.yaml", SHORT)
    run_graph(REPO / "config/graphs/one_dof_test_09.yaml", [short], tmp, DOMAIN_ID)
    record = read_run(tmp / "bag")
    return record, summarise_run(record), analyse_tracking(record, recovery_time=RECOVERY)


@pytest.fixture(scope="module")
def cosim():
    """reathm-cosim on the same shortened scenario: its parameters and its result (after the
    graph has run, so that it takes no CPU from the real-time run)."""
    params = load_scenario_parameters(
        REPO / "config/scenarios/test_09_controller_comparison.yaml")
    params.update({"cosim.trajectory.ramp_time": 2.0, "cosim.warmup": SETTLE,
                   "cosim.settle_time": SETTLE,
                   "cosim.main.phase_durations": [PHASE, PHASE, PHASE]})
    return params, run_scenario(params)


def phases_of(tracking):
    return [phase for phase in tracking["winches"]["winch_1"]["phases"] if phase["samples"]]


def test_force_tracking_works_and_improves_at_each_switch(run, cosim):
    record, summary, tracking = run
    phases = phases_of(tracking)
    assert [phase["controller"] for phase in phases] == ["feedforward", "predictive",
                                                         "model_correcting"]
    for phase, start in zip(phases, (0.0, PHASE, 2 * PHASE)):
        # Switched on the profile's clock (a 200 Hz cycle or a start-up hiccup off).
        assert phase["start"] == pytest.approx(start, abs=0.5)
        assert phase["samples"] >= 0.3 * (PHASE - SETTLE) / 0.005
    feedforward, predictive, model_correcting = (phase["mae_star"] for phase in phases)
    assert feedforward > predictive > model_correcting
    assert model_correcting < 0.05, phases                      # N, J-3 eq. (6)
    assert phases[-1]["max_abs_error"] < 0.2
    entry = tracking["winches"]["winch_1"]
    assert entry["state_rate"] == pytest.approx(200.0, rel=0.02)
    # No safe mode while the run lasts, but for the hiccups described above: at most 1 %.
    assert entry["safe_mode_fraction"] < 0.01 and entry["drive_fault_fraction"] == 0.0
    commands = record.series("/reathm/winch/winch_1/command")
    during = ((commands.stamp >= tracking["start_time"] + 0.5)
              & (commands.stamp <= tracking["start_time"] + 3 * PHASE))
    assert during.sum() > 0.9 * (3 * PHASE - 0.5) / 0.005
    assert commands.values["safe_mode"][during].mean() < 0.01, "safe pretension during the run"
    assert all(forces["within_bounds"] for forces in summary["forces"].values())
    assert [p["controller"] for p in phases_of(summary["tracking"])] == [
        "feedforward", "predictive", "model_correcting"]          # the report's own section
    # The switches went through the controller's parameters, as force_profile reported.
    switched = {key: value for d in record.diagnostics if d.name.startswith("force_profile")
                for key, value in d.values.items() if key.startswith("winch_controller.")}
    assert switched["winch_controller.controller"] == "model_correcting"
    assert switched["winch_controller.prediction.adaptive"] == "True"
    assert switched["winch_controller.spring_estimator.mode"] == "offline"
    # Eq. (20) adapts tau_pred towards the delay from drum sampling to the shaft acting on it.
    # This graph's delay lies between the servo delay tau_cs plus the viscous lag c_w / k_theta
    # (theta_c acting as soon as it is received) and reathm-cosim's effective delay (theta_c
    # acting a whole control cycle later); the configured start lies below both.
    params, result = cosim
    delays = result["delays"]
    earliest = delays["servo_delay"] + delays["viscous_equivalent_delay"]
    latest = delays["effective_delay"]
    horizon = record.series("/reathm/winch/winch_1/controller").values["prediction_horizon"]
    start, end = float(horizon[0]), float(horizon[-1])
    assert start == pytest.approx(params["winch_controller.prediction.horizon"])
    assert start < earliest
    # Moved up into the band (a drift the wrong way, or none, stays below it); 1.5 ms above it
    # at most, the tolerance of reathm-cosim's own check of the adapted horizon.
    assert earliest <= end <= latest + 1.5e-3, (start, end, earliest, latest)


def test_graph_matches_the_cosimulation_of_the_same_scenario(run, cosim):
    _, summary, tracking = run
    simulated = {phase["controller"]: phase["mae_star"]
                 for phase in cosim[1]["runs"][0]["phases"]}
    graph = {phase["controller"]: phase["mae_star"] for phase in phases_of(tracking)}
    ratios = {name: graph[name] / simulated[name] for name in simulated}
    # Generous: the graph's delays (DDS transport instead of one whole cycle) and its clocks
    # differ from the co-simulation's; the figures must still be the same size.
    assert all(0.5 < ratio < 2.0 for ratio in ratios.values()), (graph, simulated)
    assert (np.argsort(list(graph.values())).tolist()
            == np.argsort(list(simulated.values())).tolist())
