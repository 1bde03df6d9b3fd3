"""One experiment both ways: the barge surge decay over the DDS graph and through the
in-process co-simulation of the same cores, from the same configuration files, decay alike
(natural period within 1 %, linear damping within 10 %)."""
import pytest

from conftest import lease_domain, require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from reathm_bringup.bagdata import read_run
from reathm_bringup.graph import load_graph
from reathm_bringup.inprocess import run_in_process
from reathm_bringup.report import summarise_run

from conftest import REPO, write_parameter_file
from graph_support import run_graph

pytestmark = pytest.mark.ros

# Known failure, kept running (XPASS when it holds): on the 2-core x86_64 VMs of 2026-12-18 the
# nine-process graph takes ~83 % of the machine and the DDS hybrid decays with 15-60 % more
# damping than in-process (1.75-2.46 against 1.52 N s/m over seven runs; once no decay record
# at all), i.e. ~1.5 ms more tau_ws than tau_pred = 22 ms compensates (J-3 Remark 1), and the
# controllers spend ~1.6 % of the run in safe mode on stale winch states. It held on the
# machines of the earlier sessions (70 % load). Tracked in the notes of issue 8.
OVERLOADED_GRAPH = ("the DDS graph misses its timing on a 2-core VM at ~83 % load: damping "
                    "15-60 % above in-process (issue 8 notes)")

DOMAIN_ID = lease_domain()
GRAPH = REPO / "config/graphs/barge_surge_decay.yaml"
DECAY_SECONDS = 25.0


@pytest.mark.xfail(reason=OVERLOADED_GRAPH, strict=False)
def test_dds_and_in_process_decay_alike(tmp_path):
    short = write_parameter_file(tmp_path / "short.yaml", {"experiment": {
        "duration": DECAY_SECONDS, "start_timeout": 60.0}})
    dds = summarise_run(read_run(run_graph(GRAPH, [short], tmp_path / "dds", DOMAIN_ID,
                                           timeout=240)))
    bag = tmp_path / "in_process" / "bag"
    run_in_process(load_graph(GRAPH, [short]).parameters(), bag)
    in_process = summarise_run(read_run(bag))
    assert (dds["transport"], in_process["transport"]) == ("dds", "in-process")
    for summary in (dds, in_process):
        assert "period_relative_difference" in summary["decay"], summary["decay"]
    periods = [s["decay"]["hybrid"]["period"] for s in (dds, in_process)]
    dampings = [s["decay"]["hybrid"]["damping"] for s in (dds, in_process)]
    assert periods[1] == pytest.approx(periods[0], rel=0.01), periods
    assert dampings[1] == pytest.approx(dampings[0], rel=0.10), dampings
