"""Issue 15's figures from a run record (reathm_bringup.network_figures) on constructed
series with known losses and a known cut; the hosts file of make demo-hosts and its
validation (reathm_bringup.demo_hosts.load_plan); the issue's checks on constructed figures
(an added delay judged on the hop it crosses). ROS-free."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import REPO, write_parameter_file
from reathm_bringup.bagdata import DiagnosticRecord, RunRecord, Series
from reathm_bringup.demo_hosts import checks, load_plan
from reathm_bringup.network_figures import cut_episode, hop_latency, messages_lost
from reathm_common.params import ParameterError

RELEASE, DURATION, PERIOD, MOCAP = 100.0, 10.0, 0.005, 0.010


def _grid(start: float, end: float) -> np.ndarray:
    return start + PERIOD * np.arange(int(round((end - start) / PERIOD)))


def _record(drop_pose: int = 0, cut: tuple[float, float] | None = None) -> RunRecord:
    record = RunRecord(parameters={"experiment.duration": DURATION, "sim.publish_rate": 200.0,
                                   "sim.mocap.delay": MOCAP})
    samples = _grid(RELEASE - 1.0, RELEASE + DURATION)
    pose = _grid(RELEASE - 1.0 - MOCAP, RELEASE + DURATION - MOCAP)
    keep = np.ones(pose.size, bool)
    keep[np.random.default_rng(1).choice(pose.size, drop_pose, replace=False)] = False
    record.topics["/reathm/platform/pose"] = Series(pose[keep] + 0.012, pose[keep], {})
    state_force = np.full(samples.size, 12.0)
    safe = np.zeros(pose.size, bool)
    command_stamp = pose.copy()
    if cut is not None:
        safe = (pose >= cut[0] + 0.49) & (pose < cut[1] + 0.1)
        command_stamp[safe] = pose[safe] + MOCAP          # safe commands: computation time
        state_force[(samples >= cut[0] + 0.5) & (samples < cut[1] + 0.1)] = 10.0
    record.topics["/reathm/winch/w1/state"] = Series(samples + 0.001, samples,
                                                     {"force": state_force})
    record.topics["/reathm/winch/w1/command"] = Series(
        pose + 0.016, command_stamp,
        {"safe_mode": safe, "target_force": np.where(safe, 10.0, 12.0)})
    numerical = pose if cut is None else pose[(pose < cut[0]) | (pose >= cut[1] + 0.02)]
    record.topics["/reathm/load/numerical"] = Series(numerical + 0.014, numerical, {})
    return record


def test_no_loss_counts_every_sample_of_the_window():
    lost = messages_lost(_record(), RELEASE)
    assert lost["expected"] == 2000
    for topic in ("/reathm/platform/pose", "/reathm/winch/w1/state", "/reathm/winch/w1/command"):
        assert lost["topics"][topic]["lost"] == 0, topic
        assert lost["topics"][topic]["rate_hz"] == pytest.approx(200.0)
    assert lost["topics"]["/reathm/sim/pose"]["lost"] == 2000      # not recorded at all


def test_lost_samples_are_counted():
    lost = messages_lost(_record(drop_pose=37), RELEASE)["topics"]["/reathm/platform/pose"]
    assert 0 < lost["lost"] <= 37        # some of the 37 lie before the release


def test_no_release_no_window():
    assert "error" in messages_lost(_record(), None)


def test_a_cut_episode():
    start, end = RELEASE + 3.0, RELEASE + 5.0
    episode = cut_episode(_record(cut=(start, end)), start, end, stale_timeout=0.5,
                          safe_pretension=10.0, force_bounds=(1.0, 50.0))
    winch = episode["winches"]["w1"]
    assert winch["within_stale_timeout"] and 0.49 < winch["to_safe_s"] <= 0.52
    assert winch["reached_safe_pretension"] and winch["recovered"]
    assert 0.49 < winch["at_safe_pretension_s"] <= 0.6
    assert 0.09 < winch["recovered_s"] < 0.13
    assert episode["forces"]["measured"]["within_bounds"]
    assert episode["bag_holds_episode"] and episode["largest_state_gap_s"] < 0.01
    assert episode["numerical_load_during_cut"] == 0
    assert episode["all_safe_within_timeout"] and episode["all_recovered"]


def test_recovery_must_hold_and_a_later_safe_run_is_reported_apart():
    start, end = RELEASE + 3.0, RELEASE + 5.0

    def with_blip(at: float):
        record = _record(cut=(start, end))
        commands = record.topics["/reathm/winch/w1/command"]
        blip = (commands.stamp >= at) & (commands.stamp < at + 0.03)
        commands.values["safe_mode"] = commands.values["safe_mode"] | blip
        return cut_episode(record, start, end, stale_timeout=0.5, safe_pretension=10.0,
                           force_bounds=(1.0, 50.0))

    # 0.03 s of safe commands 1 s after the loop came back: it did not hold.
    flapping = with_blip(end + 1.0)
    assert not flapping["all_recovered"] and flapping["later_safe_commands"] == 0
    # The same 4 s later (another cause, e.g. a stall of the machine): reported, not judged.
    later = with_blip(end + 4.0)
    assert later["all_recovered"] and later["later_safe_commands"] == 6
    assert later["winches"]["w1"]["later_safe_first_s"] == pytest.approx(4.0, abs=0.006)


def test_a_late_safe_pretension_fails_the_timeout():
    start, end = RELEASE + 3.0, RELEASE + 5.0
    episode = cut_episode(_record(cut=(start - 0.2, end)), start - 0.2 + 0.3, end,
                          stale_timeout=0.1, safe_pretension=10.0, force_bounds=(1.0, 50.0))
    assert not episode["all_safe_within_timeout"]


def test_hops_from_the_nodes_own_timing():
    record = _record()
    for name, age in (("numerical_substructure: numerical substructure", "11.0"),
                      ("load_reference: delay compensation", "12.5"),
                      ("winch_controller_w1: winch w1 force control", "14.0")):
        record.diagnostics.append(DiagnosticRecord(1.0, name, 0, "ok", {
            "hop_age_at_start_median_ms": age, "hop_age_at_start_p99_ms": age,
            "hop_core_median_ms": "0.1"}))
    hops = hop_latency(record)["hops"]
    assert [hop["message"] for hop in hops] == ["pose", "w_I", "f_c"]
    assert [hop["increment_median_ms"] for hop in hops] == pytest.approx([1.0, 1.5, 1.5])


def test_the_hosts_file_of_make_demo_hosts():
    plan = load_plan(REPO / "config" / "hosts" / "demo_hosts.yaml")
    assert [c.name for c in plan.conditions] == ["none", "relay_none", "delay_10ms_numerical",
                                                 "loss_10pct", "cut_numerical"]
    assert plan.graph.is_file()
    assert plan.available["none"].switch == "bridge"
    assert "delay 10 ms on the frames the numerical host sends" in \
        plan.available["delay_10ms_numerical"].mechanism
    cut = plan.available["cut_numerical"]
    assert (cut.cut_link, cut.cut_seconds) == ("numerical", 2.0)


def test_a_condition_on_the_kernel_bridge_is_refused(tmp_path):
    path = write_parameter_file(tmp_path / "hosts.yaml", {"hosts": {
        "graph": str(REPO / "config" / "graphs" / "barge_surge_decay.yaml"),
        "conditions": ["slow"], "available": ["slow"],
        "slow": {"switch": "bridge", "policies": ["numerical:delay=0.01"]}}},
        section="reathm_demo_hosts")
    with pytest.raises(ParameterError, match="hosts.slow.switch"):
        load_plan(path)


def _hosts_file(tmp_path, conditions: dict, **hosts) -> Path:
    return write_parameter_file(tmp_path / "hosts.yaml", {"hosts": {
        "graph": str(REPO / "config" / "graphs" / "barge_surge_decay.yaml"),
        "conditions": list(conditions), "available": list(conditions), **conditions,
        **hosts}}, section="reathm_demo_hosts")


@pytest.mark.parametrize("condition, key", [
    ({"switch": "relay", "policies": ["nowhere:delay=0.01"]}, "hosts.c.policies[0]"),
    ({"switch": "relay", "policies": ["numerical:delay=2"]}, "hosts.c.policies[0]"),
    ({"switch": "relay", "policies": ["numerical:delay=0.01", "numerical:loss=0.1"]},
     "hosts.c.policies"),
    ({"switch": "relay", "cut": {"link": "nowhere", "seconds": 2.0}}, "hosts.c.cut.link"),
    ({"switch": "relay", "cut": {"link": "numerical"}}, "hosts.c.cut.seconds"),
    ({"switch": "relay", "cut": {"link": "numerical", "seconds": 2.0, "after": 3.0}},
     "hosts.c.cut.after"),
    ({"switch": "hub"}, "hosts.c.switch"),
    ({"switch": "relay", "parameter_files": ["missing.yaml"]}, "hosts.c.parameter_files"),
])
def test_a_malformed_condition_names_its_key(tmp_path, condition, key):
    with pytest.raises(ParameterError) as error:
        load_plan(_hosts_file(tmp_path, {"c": condition}))
    assert error.value.key == key


def test_a_malformed_hosts_file_names_its_key(tmp_path):
    with pytest.raises(ParameterError) as error:
        load_plan(_hosts_file(tmp_path, {"c": {"switch": "bridge"}}, sed=3))
    assert error.value.key == "hosts.sed" and "hosts.seed" in str(error.value)
    path = write_parameter_file(tmp_path / "nograph.yaml", {"hosts": {
        "graph": "missing.yaml", "conditions": ["c"], "available": ["c"],
        "c": {"switch": "bridge"}}}, section="reathm_demo_hosts")
    with pytest.raises(ParameterError, match="hosts.graph"):
        load_plan(path)
    with pytest.raises(ParameterError, match="hosts.available"):
        load_plan(_hosts_file(tmp_path, {"../c": {"switch": "bridge"}}))


def test_a_condition_without_a_description_is_named_by_itself(tmp_path):
    plan = load_plan(_hosts_file(tmp_path, {"plain_bridge": {"switch": "bridge"}}))
    assert plan.available["plain_bridge"].description == "plain bridge"


def _figures(hops: dict[str, float], at_drive: float, horizon: float) -> dict:
    """A condition's figures as condition_figures makes them, with its hop increments, its
    pose -> theta_c median at the drive (ms) and its horizon (s)."""
    return {"loop_closed": True,
            "veth_packets": {"numerical": {"rx_packets": 9000, "tx_packets": 9000}},
            "messages_lost": {"/reathm/load/numerical": {"lost": 0, "received": 4000,
                                                         "rate_hz": 200.0}},
            "messages_expected_per_topic": 4000,
            "fidelity": {"period_relative_difference": 0.001},
            "end_to_end_latency": {"pose_to_theta_c_at_drive": {"median_ms": at_drive},
                                   "pose_to_theta_c_recorded": {"median_ms": at_drive - 1}},
            "hop_latency": {"hops": [{"message": message, "increment_median_ms": value}
                                     for message, value in hops.items()]},
            "delay_compensation_horizon": {"median_s": horizon}}


def _delay_checks(delayed: dict) -> dict[str, bool]:
    plan = load_plan(REPO / "config" / "hosts" / "demo_hosts.yaml")
    baseline = _figures({"pose": 1.0, "w_I": 1.0, "w_ref": 0.3, "f_c": 1.5}, 14.0, 0.029)
    names = ("relay_none", "delay_10ms_numerical")
    results = checks({"relay_none": baseline, "delay_10ms_numerical": delayed},
                     {name: plan.available[name] for name in names})
    return {result["check"].split(" (")[0]: result["ok"] for result in results
            if result["condition"] == "delay_10ms_numerical"}


def test_the_added_delay_is_judged_on_the_hop_it_crosses():
    # The w_I hop rose by 10.4 ms; the pose hop by 4 ms more of CPU contention: the end to
    # end rise (14.4 ms) is reported, not judged; the horizon rose with the latency at the
    # drive.
    loaded = _figures({"pose": 5.0, "w_I": 11.4, "w_ref": 0.3, "f_c": 1.5}, 28.4, 0.0434)
    judged = _delay_checks(loaded)
    assert judged["the latency rises by 10 +- 2 ms on the w_I hop"]
    assert judged["the delay compensation's horizon follows the stamps"]
    # The hop rose by 7 ms only: the check fails whatever the end to end did.
    short = _figures({"pose": 1.0, "w_I": 8.0, "w_ref": 0.3, "f_c": 1.5}, 24.0, 0.039)
    judged = _delay_checks(short)
    assert not judged["the latency rises by 10 +- 2 ms on the w_I hop"]
    # A horizon that stayed where it was did not follow the stamps.
    fixed = _figures({"pose": 1.0, "w_I": 11.0, "w_ref": 0.3, "f_c": 1.5}, 24.0, 0.029)
    assert not _delay_checks(fixed)["the delay compensation's horizon follows the stamps"]


def test_a_condition_that_did_not_run_fails_its_check():
    results = checks({"none": {"error": "RuntimeError: the relay did not start"}}, {})
    assert [(result["check"], result["ok"]) for result in results] == [
        ("the condition ran", False)]
