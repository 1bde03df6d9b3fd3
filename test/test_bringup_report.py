"""reathm-report on a bag written here with known content: the decay of both barges, the
latency from the stamps, the force bounds, and the files it writes."""
import json
import math

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer

from reathm_bringup.bagtypes import reathm_typestore
from reathm_bringup.report import main as report_main
from reathm_bringup.report import summarise_run
from reathm_bringup.bagdata import read_run
from reathm_common.params import load_parameter_files

EPOCH = 1_700_000_000.0
RELEASE = 2.0
CABLES = ["winch_1", "winch_2", "winch_3", "winch_4"]


def _decay(t, mass, stiffness=16.0, damping=1.6, amplitude=0.2):
    natural = math.sqrt(stiffness / mass)
    ratio = damping / (2 * math.sqrt(stiffness * mass))
    damped = natural * math.sqrt(1 - ratio ** 2)
    return amplitude * np.exp(-ratio * natural * t) * (
        np.cos(damped * t) + ratio * natural / damped * np.sin(damped * t))


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    from conftest import REPO
    path = tmp_path_factory.mktemp("report") / "bag"
    params = load_parameter_files([REPO / "config/rigs/barge_configuration_2.yaml",
                                   REPO / "config/experiments/barge_surge_decay.yaml"])
    params["experiment.duration"] = 40.0
    store = reathm_typestore()
    T = store.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]

    def header(stamp):
        whole = int(stamp)
        return Header(stamp=Time(sec=whole, nanosec=int(round((stamp - whole) * 1e9))),
                      frame_id="basin")

    def pose(stamp, x):
        return T["geometry_msgs/msg/PoseStamped"](
            header=header(stamp), pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.set_custom_data("reathm.parameters", json.dumps(params))
        connections = {
            "pose": writer.add_connection("/reathm/platform/pose",
                                          "geometry_msgs/msg/PoseStamped", typestore=store),
            "ideal": writer.add_connection("/reathm/sim/ideal_pose",
                                           "geometry_msgs/msg/PoseStamped", typestore=store),
            "target": writer.add_connection("/reathm/cables/target",
                                            "reathm_msgs/msg/CableForces", typestore=store),
            "command": writer.add_connection("/reathm/winch/winch_1/command",
                                             "reathm_msgs/msg/WinchCommand", typestore=store),
            "diagnostics": writer.add_connection("/diagnostics",
                                                 "diagnostic_msgs/msg/DiagnosticArray",
                                                 typestore=store),
        }

        def write(key, log_time, message, kind):
            writer.write(connections[key], int(log_time * 1e9), store.serialize_cdr(message, kind))

        status = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=0, name="basin_sim: basin simulator", message="platform released",
            hardware_id="",
            values=[T["diagnostic_msgs/msg/KeyValue"](key="release_time",
                                                      value=f"{EPOCH + RELEASE:.6f}")])
        write("diagnostics", EPOCH + RELEASE, T["diagnostic_msgs/msg/DiagnosticArray"](
            header=header(EPOCH + RELEASE), status=[status]),
            "diagnostic_msgs/msg/DiagnosticArray")
        for k, t in enumerate(np.arange(0.0, RELEASE + 40.0, 0.005)):
            after = max(t - RELEASE, 0.0)
            stamp = EPOCH + t
            write("pose", stamp + 0.010, pose(stamp, float(_decay(after, 16.85 * 1.02 ** 2))),
                  "geometry_msgs/msg/PoseStamped")
            write("ideal", stamp, pose(stamp, float(_decay(after, 16.85))),
                  "geometry_msgs/msg/PoseStamped")
            forces = np.full(4, 10.0) + (k % 7) * 0.5
            write("target", stamp + 0.013, T["reathm_msgs/msg/CableForces"](
                header=header(stamp), cable_names=CABLES, forces=forces),
                "reathm_msgs/msg/CableForces")
            write("command", stamp + 0.014 + (0.010 if k % 50 == 0 else 0.0),
                  T["reathm_msgs/msg/WinchCommand"](
                      header=header(stamp), shaft_angle=1.0, target_force=10.0, safe_mode=False),
                  "reathm_msgs/msg/WinchCommand")
    return path


def test_summary_has_the_decays_latency_and_force_bounds(bag):
    summary = summarise_run(read_run(bag))
    decay = summary["decay"]
    # hybrid mass 1.02^2 larger => period 2 % longer
    assert decay["period_relative_difference"] == pytest.approx(0.02, abs=0.003)
    assert decay["ideal"]["mass"] == pytest.approx(16.85, rel=0.01)
    latency = summary["latency"]
    assert latency["pose"]["median_ms"] == pytest.approx(10.0, abs=0.01)
    assert latency["shaft_angle_command"]["median_ms"] == pytest.approx(14.0, abs=0.01)
    # 2 % late by 10 ms
    assert latency["shaft_angle_command"]["p99_ms"] == pytest.approx(24.0, abs=0.01)
    assert summary["forces"]["commanded"] == {"min": 10.0, "max": 13.0, "within_bounds": True}


def test_cli_writes_summary_and_plots(bag, tmp_path, capsys):
    assert report_main([str(bag), "--out", str(tmp_path / "report")]) == 0
    written = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert {"decay.png", "cable_forces.png", "latency.png"} == set(written["plots"])
    for plot in written["plots"]:
        assert (tmp_path / "report" / plot).stat().st_size > 10_000
    assert "natural period" in capsys.readouterr().out
    assert report_main([str(tmp_path / "nothing"), "--out", str(tmp_path / "r2")]) == 2


def _states_record(forces_by_winch):
    from reathm_bringup.bagdata import RunRecord, Series
    record = RunRecord(parameters={})
    for name, force in forces_by_winch.items():
        stamps = np.arange(len(force)) * 0.005
        record.topics[f"/reathm/winch/{name}/state"] = Series(
            log_time=stamps + 0.001, stamp=stamps, values={"force": np.asarray(force, float)})
    return record


def test_measured_forces_are_judged_from_the_end_of_bring_up():
    from reathm_bringup.report import _measured_forces
    f_min = 1.0
    ramp = np.linspace(0.01, 4.0, 40)           # a slack cable pulled up to 4 N in 0.2 s
    steady = np.full(100, 4.0)
    record = _states_record({"winch_1": np.r_[ramp, steady], "winch_2": np.r_[steady, steady]})
    topics = sorted(record.topics)
    entry = _measured_forces(record, topics, f_min)
    assert entry["min"] >= f_min and entry["max"] == pytest.approx(4.0)
    bring_up = entry["bring_up"]
    assert set(bring_up) == {"/reathm/winch/winch_1/state"}
    assert bring_up["/reathm/winch/winch_1/state"]["min"] == pytest.approx(0.01)
    assert bring_up["/reathm/winch/winch_1/state"]["seconds"] == pytest.approx(
        np.flatnonzero(ramp >= f_min)[0] * 0.005)
    # a cable that slackens after bring-up is a violation, and so is one never pulled up
    dipped = _states_record({"winch_1": np.r_[ramp, steady, [0.5], steady]})
    assert _measured_forces(dipped, sorted(dipped.topics), f_min)["min"] == 0.5
    never = _states_record({"winch_1": np.full(50, 0.2)})
    assert _measured_forces(never, sorted(never.topics), f_min)["min"] == pytest.approx(0.2)
    # over-tension during bring-up is judged too (only the slack start is left out)
    over = _states_record({"winch_1": np.r_[[0.01, 0.5, 60.0], steady]})
    assert _measured_forces(over, sorted(over.topics), f_min)["max"] == 60.0
