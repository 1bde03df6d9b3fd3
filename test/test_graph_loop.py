"""The whole loop through real processes over DDS (loopback, own domain): the loop closes, the
barge returns toward equilibrium, every topic flows at its rate, forces stay in bounds, and the
bag reads back."""
import numpy as np
import pytest
import yaml

from conftest import lease_domain, require_ros

require_ros()  # the DDS tier: skipped with the reason on a ROS-free set-up

from reathm_bringup.bagdata import read_run
from reathm_bringup.report import summarise_run

from conftest import write_parameter_file
from graph_support import missed_timing, run_graph

pytestmark = pytest.mark.ros

DOMAIN_ID = lease_domain()
RUN_SECONDS = 6.0


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    from conftest import REPO
    tmp = tmp_path_factory.mktemp("graph")
    short = write_parameter_file(tmp / "short.yaml", {"experiment": {
        "duration": RUN_SECONDS, "settle_time": 1.0, "start_timeout": 60.0}})
    bag = run_graph(REPO / "config/graphs/barge_surge_decay.yaml", [short], tmp, DOMAIN_ID)
    return tmp, read_run(bag)


def test_loop_closes_and_the_barge_returns_toward_equilibrium(short_run):
    _, record = short_run
    summary = summarise_run(record)
    released = summary["release_time"]
    assert released is not None, "the simulator never saw the loop closed"
    pose = record.series("/reathm/platform/pose")
    after = pose.stamp >= released
    x = pose.values["x"][after]
    held = pose.values["x"][~after]   # held at the decay offset until the loop closed
    assert held.size and held[-1] == pytest.approx(0.2, abs=0.01)
    # A quarter of the ~6.5 s surge period after release the barge passes the equilibrium.
    assert x.min() < 0.0
    # Fidelity to the twin is a claim about a loop that kept its timing: on an overloaded
    # machine the run is reported as XFAIL with the figures that show it
    # (docs/ARCHITECTURE.md, "Timing").
    missed = missed_timing(summary)
    if missed:
        pytest.xfail(f"the graph missed its timing on this machine: {missed}")
    ideal = record.series("/reathm/sim/ideal_pose")
    ideal_x = np.interp(pose.stamp[after], ideal.stamp, ideal.values["x"])
    assert np.max(np.abs(x - ideal_x)) < 0.05, "hybrid barge strays from the ideal twin"
    assert not any(summary["safe_mode_commands_during_run"].values()), \
        summary["safe_mode_commands_during_run"]


def test_every_topic_flows_at_its_rate(short_run):
    _, record = short_run
    summary = summarise_run(record)
    released = summary["release_time"]
    loop_topics = ["/reathm/platform/pose", "/reathm/load/numerical", "/reathm/load/reference",
                   "/reathm/cables/target", "/reathm/allocation/status", "/reathm/sim/ideal_pose",
                   "/reathm/sim/cable_forces"]
    for name in ("winch_1", "winch_2", "winch_3", "winch_4"):
        loop_topics += [f"/reathm/winch/{name}/{kind}"
                        for kind in ("state", "command", "controller")]
    slow = {}
    for topic in loop_topics:
        series = record.series(topic)
        window = (series.log_time >= released) & (series.log_time <= released + RUN_SECONDS - 0.5)
        rate = np.count_nonzero(window) / (RUN_SECONDS - 0.5)
        if rate <= 0.8 * 200.0:
            slow[topic] = round(rate)
    # A machine that stalled the whole graph (the simulator's samples are then lost in
    # bursts on the way) says so in its own timing figures: XFAIL with both
    # (docs/ARCHITECTURE.md, "Timing").
    missed = missed_timing(summary)
    if slow and missed:
        pytest.xfail(f"topics below 160 Hz {slow} on a machine that missed its timing: {missed}")
    assert not slow, f"topics below 160 Hz (expected 200 Hz): {slow}"
    assert any(d.name.startswith("basin_sim") for d in record.diagnostics)


def test_log_times_are_the_dds_reception_times(short_run):
    """The recorder logs each message when DDS received it, not when the recorder (polling
    every 20 ms, at normal priority under a real-time graph) got round to writing it: a
    message is logged after its stamp and, on any machine that keeps the loop alive, well
    within a quarter second of it (a recorder that logged its own write time lagged
    1.6 s median on an overloaded 2-core VM)."""
    _, record = short_run
    for topic in ("/reathm/platform/pose", "/reathm/winch/winch_1/state", "/reathm/cables/target"):
        series = record.series(topic)
        age = series.log_time - series.stamp
        assert np.all(np.diff(series.log_time) >= 0.0), f"{topic}: log times out of order"
        assert np.all(age > 0.0), f"{topic}: logged before its stamp"
        assert np.median(age) < 0.25, f"{topic}: logged {np.median(age):.3f} s after its stamp"


def test_forces_stay_within_the_rig_bounds(short_run):
    _, record = short_run
    forces = summarise_run(record)["forces"]
    assert set(forces) == {"commanded", "simulated", "measured"}
    assert all(entry["within_bounds"] for entry in forces.values()), forces


def test_bag_is_rosbag2_mcap_with_its_parameters(short_run):
    tmp, record = short_run
    metadata = yaml.safe_load(
        (tmp / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["version"] == 9 and metadata["storage_identifier"] == "mcap"
    counts = {entry["topic_metadata"]["name"]: entry["message_count"]
              for entry in metadata["topics_with_message_count"]}
    assert counts["/reathm/cables/target"] == len(record.series("/reathm/cables/target"))
    assert record.parameters["rig.name"] == "moored_barge_configuration_2"
    assert record.parameters["experiment.duration"] == RUN_SECONDS
