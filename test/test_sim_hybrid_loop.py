"""The whole loop in process (the graph's cores, no DDS): the hybrid barge decays like its
ideal twin with the predictive feedforward (17), and the simple feedforward (7) shows the
delay-induced damping of J-3 Remark 1; forces stay in bounds."""
import numpy as np
import pytest

from reathm_bringup.decay import analyse_decay
from reathm_common.params import load_parameter_files
from reathm_sim.hybrid_loop import run_hybrid_loop


@pytest.fixture(scope="module")
def params(request):
    from conftest import REPO
    merged = load_parameter_files([REPO / "config/rigs/barge_configuration_2.yaml",
                                   REPO / "config/experiments/barge_surge_decay.yaml"])
    merged["experiment.duration"] = 20.0
    return merged


def _decays(params, **overrides):
    record = run_hybrid_loop(dict(params, **overrides)).arrays()
    keep = record["times"] >= 1.0
    times = record["times"][keep] - 1.0
    hybrid = analyse_decay(times, record["pose"][keep, 0], 16.0)
    ideal = analyse_decay(times, record["twin_pose"][keep, 0], 16.0)
    return hybrid, ideal, record


def test_predictive_feedforward_keeps_the_period_of_the_ideal_twin(params):
    hybrid, ideal, record = _decays(params)
    assert hybrid.period == pytest.approx(ideal.period, rel=0.01)
    assert ideal.damping == pytest.approx(1.6, rel=0.05)   # the twin is the model itself
    # tau_pred = 18.3 ms (from the command time), tuned by decay tests: the loop reproduces
    # the graph's delays (configured transport, the controllers' cycle on f_c).
    assert hybrid.damping == pytest.approx(ideal.damping, rel=0.10)
    assert not record["safe_mode"][50:].any()
    forces = record["true_forces"]
    assert forces.min() >= 1.0 and forces.max() <= 50.0
    assert record["target_forces"].min() >= 1.0 and record["target_forces"].max() <= 50.0


@pytest.mark.parametrize("pipeline_delay", [0.0030, 0.0045])
def test_the_damping_does_not_hang_on_the_age_of_the_newest_state(params, pipeline_delay):
    """tau_pred counts from the command time (J-3 eq. (17)): f_c arriving 3.0 or 4.5 ms after
    the pose's delivery meets a drum sample of another age, and the prediction reaches that
    far further. Counted from the sample instead, the damping was 1.39 and 1.91 N s/m for
    these two delays (one 5 ms older sample costs 5 ms of prediction, J-3 Remark 1)."""
    hybrid, ideal, _ = _decays(params, **{"in_process.pipeline_delay": pipeline_delay})
    assert hybrid.damping == pytest.approx(ideal.damping, rel=0.10), hybrid.damping


def test_simple_feedforward_adds_the_delay_induced_damping_of_remark_1(params):
    hybrid, ideal, _ = _decays(params, **{"winch_controller.controller": "feedforward"})
    # Remark 1: force error -k_theta_r tau theta_w_dot per cable, i.e. a surge damping of
    # sum_i k_theta_r tau u_x,i^2 / r0 with tau = tau_ws, the age of the drum sample the
    # command is built on: the controllers cycle on each f_c (as the node does), which arrives
    # mocap delay + pipeline delay after a 5 ms sample instant, so the newest drum sample is
    # (0.010 + 0.0035) mod 0.005 = 3.5 ms old; then the command transport and tau_cs.
    sample_age = (params["sim.mocap.delay"] + params["in_process.pipeline_delay"]) % 0.005
    tau = sample_age + params["in_process.command_delay"] + params["sim.winch.servo_delay"]
    unit_x_sq = np.array([0.87, 0.87, 0.87, 0.87]) ** 2
    expected = float(np.sum(8.0 * tau * unit_x_sq / 0.06))
    assert hybrid.damping - ideal.damping == pytest.approx(expected, rel=0.25)
    assert hybrid.period > ideal.period * 1.02
