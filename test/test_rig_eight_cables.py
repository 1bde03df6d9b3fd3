"""The 8-cable barge rig (config/rigs/barge_j2_crossed_8.yaml) is a sound rig, and its graph
(config/graphs/barge_surge_decay_8_winches.yaml) runs the surge decay in-process.

- The exit points are J-2 eq. (9) at the crossed optima of Table 4 (Prioritisation 2:
  (8, -3.22), l_pa = 14.47; Prioritisation 1: (6.78, -3.25), l_pa = 15.72 by eq. (13)), as
  reathm_allocation.placement computes them from config/placement/j2_barge.yaml; the anchors
  are J-2 Table 2 (a).
- Algorithm 1 of J-2 finds no collision between cables of different fairleads or with the
  hull over N_req.
- W(eta) of eq. 2.4 (J-2 eq. (3)) has full rank m = 3 over the decay's motion and J-2's N_req
  (eq. (14)); the allocation (J-2 eq. (5)) meets every vertex of W_req (eq. (15)) at those
  poses, with forces inside [f_min, f_max] and no slack, and meets the decay's own loads
  (C-2 eq. (1): w_I = -K eta).
- The co-simulated surge decay (the same path as ``reathm-demo --transport in-process``) keeps
  the ideal twin's period within 3 %, forces in bounds, no safe pretension after release.
"""
from __future__ import annotations

import numpy as np
import pytest

from reathm_allocation.config import allocator_from_params
from reathm_allocation.kinematics import StructureMatrix
from reathm_allocation.placement.collision import check_collisions
from reathm_allocation.placement.feasibility import (
    requirement_vertices,
    structure_matrices,
    workspace_margins,
)
from reathm_allocation.placement.spec import problem_from_params
from reathm_bringup.bagdata import read_run
from reathm_bringup.graph import load_graph
from reathm_bringup.inprocess import run_in_process
from reathm_bringup.report import summarise_run
from reathm_common.params import load_parameter_file, load_parameter_files
from reathm_common.rig import rig_from_params

from conftest import REPO

RIG = REPO / "config/rigs/barge_j2_crossed_8.yaml"
GRAPH = REPO / "config/graphs/barge_surge_decay_8_winches.yaml"
EXPERIMENT = REPO / "config/experiments/barge_surge_decay.yaml"
J2 = REPO / "config/placement/j2_barge.yaml"
#: J-2 Table 4, "Crossed Configuration": (x_act, y_act) of the two sets, in cable order.
CROSSED_OPTIMA = ((8.0, -3.22), (6.78, -3.25))   # Prioritisation 2, Prioritisation 1
#: J-2 eq. (13) on Lambda_2 (x_act = 8): l_pa = 11.25 - y_act; on Lambda_3: 22.5 - x_act.
L_PA = (11.25 + 3.22, 22.5 - 6.78)
#: J-2 Table 2 (a): r_i^b in J-2's cable order.
TABLE_2A = np.array([[0.175, 0.95, 0.0], [0.175, -0.95, 0.0],
                     [-0.175, -0.95, 0.0], [-0.175, 0.95, 0.0]])
#: The decay's motion (barge_surge_decay.yaml: released from x = 0.2 m) with margin: surge
#: +-0.25 m, and sway / yaw as far as a small disturbance would take them.
DECAY_POSES = [(x, y, yaw) for x in np.linspace(-0.25, 0.25, 11)
               for y in (-0.05, 0.0, 0.05) for yaw in np.radians([-3.0, 0.0, 3.0])]


@pytest.fixture(scope="module")
def params():
    return load_parameter_files([RIG, EXPERIMENT])


@pytest.fixture(scope="module")
def rig(params):
    return rig_from_params(params)


@pytest.fixture(scope="module")
def eight_cable_problem():
    """J-2's placement problem (config/placement/j2_barge.yaml) with the rig's eight cables:
    the anchors of Table 2 (a) twice, the eq. (9) signs of each set; a coarse N_req grid."""
    values = load_parameter_file(J2)
    key = "placement_problem."
    names = [f"cable_{index}" for index in range(1, 9)]
    values[key + "cables"] = names
    for name, anchor in zip(names, np.vstack([TABLE_2A, TABLE_2A])):
        values[f"{key}{name}.anchor"] = anchor.tolist()
    for signs in ("mirror_x", "mirror_y", "crossing.z_sign"):
        values[f"{key}placement.{signs}"] = list(values[f"{key}placement.{signs}"]) * 2
    values[key + "references"] = []         # Table 2 (d), (e) are 4-cable configurations
    values[key + "reference_poses"] = []
    values.update({key + "workspace.grid.spacing": 0.5,
                   key + "workspace.grid.yaw_spacing_deg": 10.0,
                   key + "workspace.grid.boundary_points": 16})
    return problem_from_params(values)


def test_the_rig_has_eight_winches_on_three_dofs_with_the_4_winch_rigs_winches(rig):
    four = rig_from_params(load_parameter_file(REPO / "config/rigs/barge_configuration_2.yaml"))
    assert rig.cable_count == 8
    assert rig.controlled_dofs == (0, 1, 5)          # x, y, yaw: J-2 4.1.1, m = 3
    np.testing.assert_array_equal(rig.force_min, np.full(8, 1.0))   # J-2 4.1.4
    np.testing.assert_array_equal(rig.force_max, np.full(8, 50.0))
    assert rig.safe_pretension == four.safe_pretension
    reference = four.winches[0]
    for winch in rig.winches:
        assert (winch.drum_radius, winch.drum_radius_growth, winch.spring_stiffness,
                winch.spring_offset) == (reference.drum_radius, reference.drum_radius_growth,
                                         reference.spring_stiffness, reference.spring_offset)


def test_exit_points_are_j2_eq_9_at_the_crossed_optima_of_table_4(rig):
    placement = problem_from_params(load_parameter_file(J2)).placement
    expected = []
    for lead, l_pa in zip(CROSSED_OPTIMA, L_PA):
        assert placement.parameter_of(np.array(lead)) == pytest.approx(l_pa, abs=1e-9)
        assert placement.is_crossed(l_pa)            # eq. (12): y_act <= 0
        expected.append(placement.exit_points(l_pa))
    np.testing.assert_allclose(rig.exit_points, np.vstack(expected), atol=1e-12)
    np.testing.assert_allclose(rig.anchors, np.vstack([TABLE_2A, TABLE_2A]), atol=1e-12)


def test_structure_matrix_has_full_rank_over_the_decay_and_n_req(rig, eight_cable_problem):
    W_of = StructureMatrix(rig.exit_points, rig.anchors, rig.controlled_dofs)
    poses = np.vstack([np.array(DECAY_POSES), eight_cable_problem.workspace.cells()])
    for x, y, yaw in poses:
        W = W_of([x, y, 0.0, 0.0, 0.0, yaw])
        assert W.shape == (3, 8)
        singular = np.linalg.svd(W, compute_uv=False)
        # Full rank with room (1.43 at the decay poses; the yaw row has ~1 m lever arms).
        assert singular[-1] > 1.0, (x, y, yaw, singular)


def test_n_req_is_wrench_feasible_for_w_req(eight_cable_problem, rig):
    """Proposition 1 of J-2 at every check pose of N_req (eq. (14)) for W_req (eq. (15))."""
    problem = eight_cable_problem
    poses = problem.workspace.check_poses()
    margins = workspace_margins(problem, poses, structure_matrices(problem, rig.exit_points,
                                                                   poses))
    assert margins.min() > 10.0, margins.min()     # N of force range to spare


def test_cables_of_different_fairleads_keep_clear_of_each_other_and_the_hull(
        eight_cable_problem, rig):
    """Algorithm 1 of J-2 over N_req's check poses: every pair of cables that do not share a
    fairlead (winch_k and winch_k+4 do, by construction) stays further apart than delta_lim,
    and no cable runs into the hull."""
    problem = eight_cable_problem
    collisions = check_collisions(problem, rig.exit_points, problem.workspace.check_poses())
    distances = collisions.cable_distances.copy()
    for index in range(4):
        distances[:, index, index + 4] = distances[:, index + 4, index] = np.inf
    assert distances.min() > problem.hull.critical_distance, distances.min()
    assert collisions.hull_distances.min() > problem.hull.critical_distance


def test_allocation_meets_w_req_and_the_decay_loads_within_bounds(params, rig,
                                                                   eight_cable_problem):
    allocator = allocator_from_params(params, rig)
    W_of = StructureMatrix(rig.exit_points, rig.anchors, rig.controlled_dofs)
    stiffness = np.array(params["numerical.mooring.stiffness"])     # C-2 eq. (1)
    poses = np.array(DECAY_POSES)
    vertices, _ = requirement_vertices(eight_cable_problem, poses)  # (P, 8, 3)
    solved = 0
    for pose, pose_vertices in zip(poses, vertices):
        W = W_of([pose[0], pose[1], 0.0, 0.0, 0.0, pose[2]])
        for w_ref in [-stiffness * pose, *pose_vertices]:
            solution = allocator.solve(W, w_ref)
            assert solution.feasible and not solution.slack_active, (pose, w_ref)
            assert np.all(solution.forces > rig.force_min)
            assert np.all(solution.forces < rig.force_max)
            np.testing.assert_allclose(W @ solution.forces, w_ref, atol=1e-3)
            solved += 1
    assert solved == len(poses) * 9


@pytest.fixture(scope="module")
def decay_summary(tmp_path_factory):
    """The 8-winch graph's experiment, in-process, recorded and summarised as `reathm-demo
    --transport in-process` does (reathm_bringup.demo._run_in_process)."""
    layout = load_graph(GRAPH)
    # basin_sim, numerical, and the control computer's nodes composed, handing over directly
    assert [p.name for p in layout.processes_for(None)] == ["basin_sim",
                                                            "numerical_substructure", "control"]
    assert layout.intra_process
    parameters = layout.parameters()
    parameters["experiment.duration"] = 20.0
    bag = tmp_path_factory.mktemp("eight") / "bag"
    ran = run_in_process(parameters, bag)
    assert ran["transport"] == "in-process"
    return summarise_run(read_run(bag))


def test_the_co_simulated_decay_keeps_the_twins_period_forces_in_bounds(decay_summary):
    summary = decay_summary
    decay = summary["decay"]
    assert abs(decay["period_relative_difference"]) < 0.03
    assert decay["ideal"]["period"] == pytest.approx(decay["predicted_period"], rel=0.01)
    for kind in ("commanded", "simulated", "measured"):
        assert summary["forces"][kind]["within_bounds"], (kind, summary["forces"][kind])
    commands = summary["safe_mode_commands_during_run"]
    assert sorted(commands) == [f"/reathm/winch/winch_{index}/command" for index in range(1, 9)]
    assert not any(commands.values()), commands
    assert sorted(summary["tracking"]["winches"]) == [f"winch_{index}" for index in range(1, 9)]
    assert summary["allocation"]["slack_active"] == 0


def test_the_loop_benchmark_counts_safe_pretension_episodes_of_each_of_eight_winches():
    """bench/loop.py: an episode is a run of consecutive safe-mode commands stamped while the
    experiment ran (release .. release + duration), one count per winch of the rig."""
    import importlib.util

    from reathm_bringup.bagdata import RunRecord, Series
    spec = importlib.util.spec_from_file_location("bench_loop", REPO / "bench/loop.py")
    bench_loop = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench_loop)
    stamps = np.arange(40) * 0.005                       # 0 .. 0.195 s
    record = RunRecord(parameters={})
    for index in range(1, 9):
        safe = np.zeros(40, dtype=bool)
        safe[:3] = True                                  # start-up, before release: not counted
        if index % 2 == 0:
            safe[10:13] = True                           # one episode ...
            safe[20] = True                              # ... and another
        if index == 7:
            safe[35:] = True                             # runs past the end of the run
        # delivered out of stamp order: the count follows the stamps
        order = np.r_[np.arange(1, 40), 0]
        record.topics[f"/reathm/winch/winch_{index}/command"] = Series(
            log_time=stamps[order] + 0.001, stamp=stamps[order],
            values={"safe_mode": safe[order]})
    episodes = bench_loop.safe_pretension_episodes(record, start=0.025, end=0.18)
    expected = {f"/reathm/winch/winch_{index}/command": 2 if index % 2 == 0 else 0
                for index in range(1, 9)}
    expected["/reathm/winch/winch_7/command"] = 1        # from 0.175 s, inside until 0.18 s
    assert episodes == expected
    everything = bench_loop.safe_pretension_episodes(record, start=None, end=None)
    assert everything["/reathm/winch/winch_1/command"] == 1      # the start-up run counts
