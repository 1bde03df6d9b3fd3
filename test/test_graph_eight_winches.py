"""The 8-winch barge graph (config/graphs/barge_surge_decay_8_winches.yaml) through real
processes over DDS (loopback, own domain): one winch controller per cable of the 8-cable rig,
the loop closes, every winch's topics flow, f_c names eight cables, forces stay in bounds."""
import pytest

from conftest import lease_domain, require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from reathm_bringup.bagdata import read_run
from reathm_bringup.report import summarise_run

from conftest import write_parameter_file
from graph_support import missed_timing, run_graph

pytestmark = pytest.mark.ros

DOMAIN_ID = lease_domain()
RUN_SECONDS = 6.0
CABLES = [f"winch_{index}" for index in range(1, 9)]


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    from conftest import REPO
    tmp = tmp_path_factory.mktemp("graph8")
    short = write_parameter_file(tmp / "short.yaml", {"experiment": {
        "duration": RUN_SECONDS, "settle_time": 1.0, "start_timeout": 60.0}})
    bag = run_graph(REPO / "config/graphs/barge_surge_decay_8_winches.yaml", [short], tmp,
                    DOMAIN_ID)
    return read_run(bag)


def test_every_winch_of_the_eight_is_controlled_and_the_loop_closes(short_run):
    record = short_run
    summary = summarise_run(record)
    assert record.parameters["rig.name"] == "moored_barge_j2_crossed_8"
    assert summary["release_time"] is not None, "the simulator never saw the loop closed"
    target = record.series("/reathm/cables/target")
    assert len(target) > 0
    for cable in CABLES:
        for kind in ("state", "command", "controller"):
            assert len(record.series(f"/reathm/winch/{cable}/{kind}")) > 0, (cable, kind)
    assert sorted(summary["safe_mode_commands_during_run"]) == [
        f"/reathm/winch/{cable}/command" for cable in CABLES]
    forces = summary["forces"]
    assert all(entry["within_bounds"] for entry in forces.values()), forces
    pose = record.series("/reathm/platform/pose")
    after = pose.stamp >= summary["release_time"]
    assert pose.values["x"][after].min() < 0.0      # a quarter period after release: past 0
    missed = missed_timing(summary)
    if missed:
        pytest.xfail(f"the graph missed its timing on this machine: {missed}")
    assert not any(summary["safe_mode_commands_during_run"].values()), \
        summary["safe_mode_commands_during_run"]
