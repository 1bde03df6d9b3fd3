"""The whole loop through real processes over DDS (loopback, own domain): the loop closes, the
barge returns toward equilibrium, every topic flows at its rate, forces stay in bounds, and the
bag reads back."""
import subprocess

import numpy as np
import pytest
import yaml

from reathm_bringup.bagdata import read_run
from reathm_bringup.report import summarise_run
from reathm_bringup.launch import resolve_executable

from conftest import write_parameter_file
from graph_support import log_tail

DOMAIN_ID = 61
RUN_SECONDS = 6.0


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, repo=None):
    from conftest import REPO
    tmp = tmp_path_factory.mktemp("graph")
    short = write_parameter_file(tmp / "short.yaml", {"experiment": {
        "duration": RUN_SECONDS, "settle_time": 1.0, "start_timeout": 60.0}})
    document = yaml.safe_load((REPO / "config/graphs/barge_surge_decay.yaml").read_text())
    graph = document["reathm_launch"]["ros__parameters"]["graph"]
    graph["parameter_files"] = [str((REPO / "config/graphs" / p).resolve())
                                for p in graph["parameter_files"]] + [str(short)]
    (tmp / "graph.yaml").write_text(yaml.safe_dump(document))
    completed = subprocess.run(
        [resolve_executable("reathm_bringup", "reathm-launch"), str(tmp / "graph.yaml"), "--all",
         "--domain-id", str(DOMAIN_ID), "--record", str(tmp / "bag"), "--log-dir", str(tmp / "logs")],
        capture_output=True, text=True, timeout=180)
    logs = "\n".join(f"--- {p.name}\n{log_tail(p)}" for p in sorted((tmp / "logs").glob("*.log")))
    assert completed.returncode == 0, completed.stdout + completed.stderr + logs
    return tmp, read_run(tmp / "bag")


def test_loop_closes_and_the_barge_returns_toward_equilibrium(short_run):
    _, record = short_run
    summary = summarise_run(record)
    released = summary["release_time"]
    assert released is not None, "the simulator never saw the loop closed"
    pose = record.series("/reathm/platform/pose")
    after = pose.stamp >= released
    x = pose.values["x"][after]
    assert x[0] == pytest.approx(0.2, abs=0.01)
    # A quarter of the ~6.5 s surge period after release the barge passes the equilibrium.
    assert x.min() < 0.0
    ideal = record.series("/reathm/sim/ideal_pose")
    ideal_x = np.interp(pose.stamp[after], ideal.stamp, ideal.values["x"])
    assert np.max(np.abs(x - ideal_x)) < 0.05, "hybrid barge strays from the ideal twin"
    assert not any(summary["safe_mode_commands_during_run"].values()), \
        summary["safe_mode_commands_during_run"]


def test_every_topic_flows_at_its_rate(short_run):
    _, record = short_run
    released = summarise_run(record)["release_time"]
    loop_topics = ["/reathm/platform/pose", "/reathm/load/numerical", "/reathm/load/reference",
                   "/reathm/cables/target", "/reathm/allocation/status", "/reathm/sim/ideal_pose",
                   "/reathm/sim/cable_forces"]
    for name in ("winch_1", "winch_2", "winch_3", "winch_4"):
        loop_topics += [f"/reathm/winch/{name}/{kind}" for kind in ("state", "command", "controller")]
    for topic in loop_topics:
        series = record.series(topic)
        window = (series.log_time >= released) & (series.log_time <= released + RUN_SECONDS - 0.5)
        rate = np.count_nonzero(window) / (RUN_SECONDS - 0.5)
        assert rate > 0.8 * 200.0, f"{topic} at {rate:.0f} Hz, expected 200 Hz"
    assert any(d.name.startswith("basin_sim") for d in record.diagnostics)


def test_forces_stay_within_the_rig_bounds(short_run):
    _, record = short_run
    forces = summarise_run(record)["forces"]
    assert set(forces) == {"commanded", "simulated", "measured"}
    assert all(entry["within_bounds"] for entry in forces.values()), forces


def test_bag_is_rosbag2_mcap_with_its_parameters(short_run):
    tmp, record = short_run
    metadata = yaml.safe_load((tmp / "bag" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["version"] == 9 and metadata["storage_identifier"] == "mcap"
    counts = {entry["topic_metadata"]["name"]: entry["message_count"]
              for entry in metadata["topics_with_message_count"]}
    assert counts["/reathm/cables/target"] == len(record.series("/reathm/cables/target"))
    assert record.parameters["rig.name"] == "moored_barge_configuration_2"
    assert record.parameters["experiment.duration"] == RUN_SECONDS
