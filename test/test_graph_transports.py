"""One experiment both ways: the barge surge decay over the DDS graph and through the
in-process co-simulation of the same cores, from the same configuration files, decay alike
(natural period within 1 %, linear damping within 10 %).

The in-process loop takes the transport delays the DDS run measured on its stamps (the
report's ``measured_loop_delays``), as the experiment file's ``in_process`` keys are meant to
be set: what is compared is the co-simulation's model of the graph, not this machine's speed
(J-3 Remark 1: each ms of delay the load reference's horizon does not compensate adds ~0.4 N
s/m of surge damping, a quarter of the twin's). A DDS run that missed its timing (safe
pretension, p99 beyond the budget) is reported as XFAIL with its figures: fidelity is a claim
about a loop that kept its timing."""
import pytest

from conftest import lease_domain, require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from reathm_bringup.bagdata import read_run
from reathm_bringup.graph import load_graph
from reathm_bringup.inprocess import run_in_process
from reathm_bringup.report import summarise_run

from conftest import REPO, write_parameter_file
from graph_support import missed_timing, run_graph

pytestmark = pytest.mark.ros

# Known to fail now and then, kept running (XPASS when it holds). It failed every time while
# tau_pred counted from the newest drum sample (DDS 1.97 against 1.78 N s/m in-process): a state
# arriving after the f_c cost that cycle 5 ms of prediction. Counted from the command time (J-3
# eq. (17)), it held in 5 of 6 runs on the 2-core VM of 2026-12-18. What is left: the in-process
# damping still steps with the command delay (the servo's zero-order hold is seen at the 1 ms
# RK4's stages, a 0.5 ms grid), which the DDS graph's jitter averages out (docs/ARCHITECTURE.md,
# "The same cores in one process").
CONSTANT_DELAYS = ("the in-process loop models the graph's delays as constants on a 0.5 ms "
                   "grid; the DDS graph's jitter averages over it (docs/ARCHITECTURE.md)")

DOMAIN_ID = lease_domain()
GRAPH = REPO / "config/graphs/barge_surge_decay.yaml"
DECAY_SECONDS = 25.0


@pytest.mark.xfail(reason=CONSTANT_DELAYS, strict=False)
def test_dds_and_in_process_decay_alike(tmp_path):
    short = write_parameter_file(tmp_path / "short.yaml", {"experiment": {
        "duration": DECAY_SECONDS, "start_timeout": 60.0}})
    dds = summarise_run(read_run(run_graph(GRAPH, [short], tmp_path / "dds", DOMAIN_ID,
                                           timeout=240)))
    missed = missed_timing(dds)
    if missed:
        pytest.xfail(f"the DDS graph missed its timing on this machine: {missed}")
    delays = dds["measured_loop_delays"]
    params = load_graph(GRAPH, [short]).parameters()
    params.update({f"in_process.{key}": value for key, value in delays.items()})
    bag = tmp_path / "in_process" / "bag"
    run_in_process(params, bag)
    in_process = summarise_run(read_run(bag))
    assert (dds["transport"], in_process["transport"]) == ("dds", "in-process")
    for summary in (dds, in_process):
        assert "period_relative_difference" in summary["decay"], summary["decay"]
    periods = [s["decay"]["hybrid"]["period"] for s in (dds, in_process)]
    dampings = [s["decay"]["hybrid"]["damping"] for s in (dds, in_process)]
    assert periods[1] == pytest.approx(periods[0], rel=0.01), periods
    assert dampings[1] == pytest.approx(dampings[0], rel=0.10), (dampings, delays)
    assert in_process["in_process_delays"] == pytest.approx(delays)
