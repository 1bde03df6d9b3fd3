"""The four sources of load actuation error of thesis Table 2.1 (reathm_bringup.load_errors)
in the report of a run: they add up to the total load error w - w_I, computed here
independently; with ideal actuators the estimation and tracking sources are the load-cell
noise alone; without delay compensation the delay-induced source is K x_dot tau; and the
alignment rules (f_c in effect by receive time, w_ref by stamp) on synthetic arrays."""
from __future__ import annotations

import json

import numpy as np
import pytest

from reathm_allocation.kinematics import structure_matrix
from reathm_bringup.bagdata import DiagnosticRecord, RunRecord, Series, read_run
from reathm_bringup.graph import load_graph
from reathm_bringup.inprocess import run_in_process
from reathm_bringup.load_errors import (
    SOURCE_NAMES, load_error_sources, match_stamps, target_receipts, targets_in_effect,
)
from reathm_bringup.report import headline, summarise_run, write_report
from reathm_common.rig import rig_from_params

from conftest import REPO

GRAPH = REPO / "config/graphs/barge_surge_decay.yaml"
IDEAL_GRAPH = REPO / "config/graphs/barge_ideal_actuators.yaml"
DURATION = 10.0           # s after the 1 s hold of run_in_process
SAMPLE_PERIOD = 0.005     # s, the simulator's sample grid
#: s, pose acquisition -> f_c at the actuators in-process: mocap 10 ms + pipeline 3.5 ms.
INHERENT_DELAY = 0.0135
POSE_FIELDS = ("x", "y", "z", "roll", "pitch", "yaw")


def _in_process_run(tmp_path_factory, graph, **overrides):
    params = load_graph(graph).parameters()
    params["experiment.duration"] = DURATION
    params.update(overrides)
    bag = tmp_path_factory.mktemp("load_errors") / "bag"
    run_in_process(params, bag)
    return bag, read_run(bag)


@pytest.fixture(scope="module")
def barge_run(tmp_path_factory):
    """The default barge surge decay (winches, delay compensation), in-process."""
    return _in_process_run(tmp_path_factory, GRAPH)


@pytest.fixture(scope="module")
def ideal_run(tmp_path_factory):
    """Ideal actuators (f = f_c from its arrival) without delay compensation (horizon 0): the
    force delay alone. One run serves both checks below: source (1) depends on w_ref and w_I
    only, (3) and (4) on the forces only."""
    return _in_process_run(tmp_path_factory, IDEAL_GRAPH, **{"load_reference.horizon": 0.0})


def _pose_rows(record: RunRecord, topic: str, stamps: np.ndarray) -> np.ndarray:
    """(k, 6) poses of ``topic`` at ``stamps`` (each must be there)."""
    series = record.series(topic)
    index = match_stamps(series.stamp, stamps)
    assert np.all(index >= 0), f"{topic} lacks stamps"
    return np.column_stack([series.values[name][index] for name in POSE_FIELDS])


def _structure_matrices(record: RunRecord, poses: np.ndarray) -> np.ndarray:
    rig = rig_from_params(record.parameters)
    return np.array([structure_matrix(pose, rig.exit_points, rig.anchors,
                                      list(rig.controlled_dofs)) for pose in poses])


def _targets_at(record: RunRecord, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(f_c in effect, its stamp) at each sample instant, from the raw series."""
    target = record.series("/reathm/cables/target")
    index = targets_in_effect(times, target.log_time)
    assert np.all(index >= 0)
    return target.values["forces"][index], target.stamp[index]


# -- the default barge decay: the identity and the report ------------------------------------
def test_the_four_sources_add_up_to_the_total_load_error(barge_run):
    _, record = barge_run
    sources = load_error_sources(record)
    params = record.parameters
    # Independently: w - w_I = W(eta) f - w_I with W at the true pose, the true tensions
    # and w_I of the linear mooring of C-2 eq. (1) at the true pose (a decay: no excitation).
    poses = _pose_rows(record, "/reathm/sim/pose", sources.times)
    forces = record.series("/reathm/sim/cable_forces")
    true_forces = forces.values["forces"][match_stamps(forces.stamp, sources.times)]
    applied = np.einsum("kmn,kn->km", _structure_matrices(record, poses), true_forces)
    stiffness = np.asarray(params["numerical.mooring.stiffness"], dtype=float)
    numerical = -stiffness * poses[:, [0, 1, 5]]
    total = applied - numerical
    scale = np.max(np.abs(total))
    assert scale > 0.05   # N: a real error to add up to
    np.testing.assert_allclose(sources.total, total, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(sources.source_sum(), total, rtol=0, atol=1e-9 * scale)
    assert sources.identity_residual() <= 1e-9 * scale
    # Every sample from the release on is used (nothing lost in-process; f_c long in effect).
    selection = sources.selection
    assert selection.before_release == int(round(1.0 / SAMPLE_PERIOD))
    assert selection.before_first_target == 0 and not selection.unmatched
    assert selection.used == selection.recorded - selection.before_release
    assert sources.times.size == int(round(DURATION / SAMPLE_PERIOD)) + 1
    assert sources.dof_names == ("x", "y", "yaw") and sources.dominant_dof() == "x"


def test_the_allocation_source_splits_into_the_pose_and_the_residual(barge_run):
    """(2) = W f_c - w_ref = (W - W_hat) f_c + (W_hat f_c - w_ref), W_hat at the measured pose
    of the f_c's stamp: recomputed here from that pose, it matches the split that the module
    takes from AllocationStatus.load_error."""
    _, record = barge_run
    sources = load_error_sources(record)
    target_forces, target_stamps = _targets_at(record, sources.times)
    np.testing.assert_array_equal(target_stamps, sources.target_stamps)
    measured_poses = _pose_rows(record, "/reathm/platform/pose", target_stamps)
    true_poses = _pose_rows(record, "/reathm/sim/pose", sources.times)
    difference = (_structure_matrices(record, true_poses)
                  - _structure_matrices(record, measured_poses))
    np.testing.assert_allclose(sources.allocation_structure_matrix,
                               np.einsum("kmn,kn->km", difference, target_forces),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(sources.force_allocation,
                               sources.allocation_structure_matrix
                               + sources.allocation_residual, rtol=0, atol=1e-15)
    assert np.max(np.abs(sources.allocation_residual)) < 1e-3   # feasible: ~solver tolerance


def test_every_report_of_the_run_has_the_sources(barge_run, tmp_path):
    bag, record = barge_run
    summary = summarise_run(record)
    section = summary["load_error_sources"]
    assert section["dofs"] == ["x", "y", "yaw"]
    assert section["units"] == {"x": "N", "y": "N", "yaw": "N m"}
    for name in (*SOURCE_NAMES, "allocation_structure_matrix", "allocation_residual", "total"):
        assert set(section["rms"][name]) == {"x", "y", "yaw"}
        assert all(np.isfinite(value) for value in section["rms"][name].values())
    assert section["identity_residual"] <= 1e-9 * section["total_max_abs"]
    assert section["samples"]["used"] == int(round(DURATION / SAMPLE_PERIOD)) + 1
    assert section["samples"]["left_out"]["before_release"] == 200
    lines = [line for line in headline(summary) if line.startswith("load errors")]
    assert len(lines) == 1 and "RMS in x [N]" in lines[0]
    written = write_report(bag, tmp_path / "report")
    assert "load_errors.png" in written["plots"]
    assert (tmp_path / "report" / "load_errors.png").stat().st_size > 10_000
    stored = json.loads((tmp_path / "report" / "summary.json").read_text())
    for name, by_dof in section["rms"].items():
        assert stored["load_error_sources"]["rms"][name] == pytest.approx(by_dof)


# -- ideal actuators, no delay compensation -------------------------------------------------
def test_with_ideal_actuators_estimation_and_tracking_are_the_load_cell_noise(ideal_run):
    _, record = ideal_run
    params = record.parameters
    assert params["sim.actuators"] == "ideal"
    sources = load_error_sources(record)
    # f = f_c exactly at every sample: the f_c in effect by its receive time is what pulls.
    target_forces, _ = _targets_at(record, sources.times)
    forces = record.series("/reathm/sim/cable_forces")
    np.testing.assert_array_equal(forces.values["forces"][
        match_stamps(forces.stamp, sources.times)], target_forces)
    # So (3) + (4) = W (f - f_c) = 0, and (3) = -(4) = -W eps, eps the load-cell noise of
    # eq. 2.8 (no scale error, no bias here): RMS sigma sqrt(sum_i W_ji^2) per DOF.
    np.testing.assert_allclose(sources.force_estimation + sources.target_force_tracking, 0.0,
                               rtol=0, atol=1e-12)
    assert params["sim.load_cell.scale_error"] == 0.0 and params["sim.load_cell.bias"] == 0.0
    matrices = _structure_matrices(record, _pose_rows(record, "/reathm/sim/pose", sources.times))
    expected = params["sim.load_cell.noise"] * np.sqrt(np.mean(np.sum(matrices ** 2, axis=2),
                                                               axis=0))
    rms = sources.rms_by_dof()
    for column, dof in enumerate(sources.dof_names):
        assert rms["force_estimation"][dof] == pytest.approx(expected[column], rel=0.08)
        assert rms["target_force_tracking"][dof] == pytest.approx(expected[column], rel=0.08)


def test_without_compensation_the_delay_source_is_stiffness_times_velocity_times_delay(
        ideal_run):
    """C-2 eq. (12)'s mechanism: with horizon 0, w_ref is w_I of a pose tau old, so
    w_ref - w_I = -K (x(t - tau) - x(t)) ~ K x_dot tau in surge. At the sample instants tau
    is the age of the f_c in effect: the inherent 13.5 ms (mocap 10 ms + pipeline 3.5 ms)
    until f_c arrives, rounded up to the 5 ms sample grid: 15 ms at every sample. The
    regression of source (1) on K x_dot gives that tau (the mocap noise through the
    predictor is the scatter); its RMS matches K RMS(x_dot) times the inherent delay within
    the hold's 1.5 ms."""
    _, record = ideal_run
    sources = load_error_sources(record)
    np.testing.assert_allclose(sources.target_ages, 0.015, atol=2e-6)
    pose = record.series("/reathm/sim/pose")
    times = pose.stamp - pose.stamp[0]
    velocity = np.gradient(pose.values["x"], times)[match_stamps(pose.stamp, sources.times)]
    stiffness = float(record.parameters["numerical.mooring.stiffness"][0])
    surge = sources.delay_induced[:, sources.dof_names.index("x")]
    fitted_delay = np.dot(surge, velocity) / np.dot(velocity, velocity) / stiffness
    assert fitted_delay == pytest.approx(0.015, rel=0.03)
    expected_rms = stiffness * np.sqrt(np.mean(velocity ** 2)) * INHERENT_DELAY
    assert sources.rms_by_dof()["delay_induced"]["x"] == pytest.approx(expected_rms, rel=0.2)


# -- the alignment rules on synthetic arrays ------------------------------------------------
def test_the_target_in_effect_is_the_last_received_by_the_sample():
    samples = np.array([0.000, 0.005, 0.010, 0.015, 0.020])
    received = np.array([0.003, 0.005, 0.012, 0.012])   # one exactly at a sample, two at once
    np.testing.assert_array_equal(targets_in_effect(samples, received), [-1, 1, 1, 3, 3])
    with pytest.raises(ValueError):
        targets_in_effect(samples, received[::-1])


def test_stamps_match_exactly_whatever_the_order_recorded():
    stamps = 1.7e9 + np.array([0.010, 0.000, 0.005, 0.005])
    queries = 1.7e9 + np.array([0.005, 0.007, 0.010, 0.0])
    np.testing.assert_array_equal(match_stamps(stamps, queries), [3, -1, 0, 1])


EPOCH = 1.7e9


def _synthetic_record() -> tuple[RunRecord, dict]:
    """A run of 8 samples (5 ms), released at the third; f_c stamped with sample k's pose
    received 13.5 ms later; w_ref recorded out of stamp order plus one without an f_c; one
    winch state lost. Every value is distinct, so a wrong match shows."""
    params = load_graph(GRAPH).parameters()
    rig = rig_from_params(params)
    count = rig.cable_count
    times = EPOCH + SAMPLE_PERIOD * np.arange(8)
    x = 0.01 * np.arange(1, 9)                   # true surge, m
    zeros = np.zeros(8)
    true_pose = Series(times, times, {"x": x, "y": zeros, "z": zeros, "roll": zeros,
                                      "pitch": zeros, "yaw": zeros})
    names = np.array([list(rig.cable_names)] * 8)
    true_forces = 10.0 + 0.1 * np.arange(8)[:, None] + 0.01 * np.arange(count)[None, :]
    samples = Series(times, times, {"forces": true_forces, "cable_names": names})
    target_stamps = times[:6]
    target_forces = 11.0 + 0.2 * np.arange(6)[:, None] + 0.03 * np.arange(count)[None, :]
    targets = Series(target_stamps + INHERENT_DELAY, target_stamps,
                     {"forces": target_forces, "cable_names": names[:6]})
    # w_ref: one per stamp with a distinct surge value, logged in reversed order, and one
    # more (the latest received) whose stamp no f_c carries.
    reference_stamps = np.concatenate([times[:6][::-1], [times[6]]])
    reference_x = 100.0 + 1000.0 * (reference_stamps - EPOCH)
    wrench = {field: np.zeros(7) for field in ("fy", "fz", "mx", "my", "mz")}
    references = Series(EPOCH + 0.0134 + np.arange(7) * 1e-4, reference_stamps,
                        {"fx": reference_x, **wrench})
    residuals = 1e-3 * np.column_stack([np.arange(6), -np.arange(6), 2 * np.arange(6)])
    solved = {"iterations": np.full(6, 3), "solve_time": np.full(6, 1e-4),
              "converged": np.ones(6, dtype=bool), "slack_active": np.zeros(6, dtype=bool),
              "fallback": np.zeros(6, dtype=bool)}
    statuses = Series(target_stamps + INHERENT_DELAY, target_stamps,
                      {"load_error": residuals, **solved})
    record = RunRecord(parameters=params, topics={
        "/reathm/sim/cable_forces": samples, "/reathm/sim/pose": true_pose,
        "/reathm/cables/target": targets, "/reathm/load/reference": references,
        "/reathm/allocation/status": statuses})
    for index, name in enumerate(rig.cable_names):
        keep = np.arange(8) != 6 if index == 2 else np.ones(8, dtype=bool)   # one state lost
        measured = true_forces[:, index] + 0.05 * (index + 1)
        record.topics[f"/reathm/winch/{name}/state"] = Series(
            times[keep], times[keep], {"force": measured[keep]})
    record.diagnostics.append(DiagnosticRecord(times[2], "basin_sim: basin simulator",
                                               0, "platform released",
                                               {"release_time": f"{times[2]:.6f}"}))
    expected = {"times": times, "x": x, "true_forces": true_forces,
                "target_stamps": target_stamps, "target_forces": target_forces,
                "reference_x": dict(zip(reference_stamps, reference_x)),
                "residuals": residuals, "rig": rig, "stiffness": params[
                    "numerical.mooring.stiffness"][0]}
    return record, expected


def test_sources_take_the_target_by_receive_time_and_w_ref_by_its_stamp():
    record, expected = _synthetic_record()
    sources = load_error_sources(record)
    times = expected["times"]
    # Samples 0, 1: before the release; 2: no f_c received yet (the first arrives at
    # 13.5 ms); 6: a winch state missing. Used: 3, 4, 5, 7.
    selection = sources.selection
    assert (selection.before_release, selection.before_first_target) == (2, 1)
    assert selection.unmatched == {"/reathm/winch/winch_3/state": 1}
    used = [3, 4, 5, 7]
    np.testing.assert_array_equal(sources.times, times[used])
    # f_c in effect: received by t (t_k - 13.5 ms -> the stamp of sample k - 3) ...
    in_effect = [0, 1, 2, 4]
    np.testing.assert_array_equal(sources.target_stamps, expected["target_stamps"][in_effect])
    # ... and w_ref is the one of that stamp, not the latest received.
    reference_x = np.array([expected["reference_x"][stamp] for stamp in sources.target_stamps])
    w_i = -expected["stiffness"] * expected["x"][used]
    np.testing.assert_allclose(sources.numerical_load[:, 0], w_i, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sources.delay_induced[:, 0], reference_x - w_i, atol=1e-9)
    np.testing.assert_allclose(sources.allocation_residual,
                               expected["residuals"][in_effect], rtol=0, atol=0)
    rig = expected["rig"]
    poses = np.zeros((4, 6))
    poses[:, 0] = expected["x"][used]
    matrices = np.array([structure_matrix(pose, rig.exit_points, rig.anchors,
                                          list(rig.controlled_dofs)) for pose in poses])
    commanded = np.einsum("kmn,kn->km", matrices, expected["target_forces"][in_effect])
    applied = np.einsum("kmn,kn->km", matrices, expected["true_forces"][used])
    reference = np.zeros((4, 3))
    reference[:, 0] = reference_x
    np.testing.assert_allclose(sources.force_allocation, commanded - reference, atol=1e-9)
    np.testing.assert_allclose(sources.applied_load, applied, atol=1e-12)
    np.testing.assert_allclose(sources.force_estimation + sources.target_force_tracking,
                               applied - commanded, atol=1e-9)
    assert sources.identity_residual() < 1e-9
    np.testing.assert_allclose(sources.target_ages, [0.015, 0.015, 0.015, 0.015], atol=2e-6)


def test_a_run_without_the_true_pose_says_so_in_the_report():
    record, _ = _synthetic_record()
    del record.topics["/reathm/sim/pose"]
    section = summarise_run(record)["load_error_sources"]
    assert "/reathm/sim/pose" in section["error"]
    assert any(line.startswith("load errors (thesis Table 2.1): not available")
               for line in headline(summarise_run(record)))


def test_a_target_counts_from_the_first_theta_c_that_carries_its_stamp_when_earlier():
    """A composed control process writes f_c's DDS copy after its controllers had it: the
    first theta_c of that stamp tells when (a safe-pretension one does not), and the
    receipts keep the order received."""
    stamps = np.array([0.000, 0.005, 0.010])
    targets = Series(log_time=np.array([0.0112, 0.0162, 0.0212]), stamp=stamps, values={})
    command = Series(log_time=np.array([0.0108, 0.0170, 0.0150]),
                     stamp=np.array([0.000, 0.005, 0.010]),
                     values={"safe_mode": np.array([False, False, True])})
    later = Series(log_time=np.array([0.0111, 0.0159]), stamp=np.array([0.000, 0.005]),
                   values={"safe_mode": np.array([False, False])})
    record = RunRecord(parameters={}, topics={
        "/reathm/cables/target": targets, "/reathm/winch/winch_1/command": command,
        "/reathm/winch/winch_2/command": later})
    np.testing.assert_allclose(target_receipts(record, targets), [0.0108, 0.0159, 0.0212])
    bare = RunRecord(parameters={}, topics={"/reathm/cables/target": targets})
    np.testing.assert_allclose(target_receipts(bare, targets), targets.log_time)
