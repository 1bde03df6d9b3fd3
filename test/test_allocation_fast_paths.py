"""The slacked ForceAllocator's per-message path (J-2 eq. (5) with slack, the force_allocation
node's use): warm-started along long smooth trajectories of the two configured rigs (4 and 8
cables, x, y, yaw), after random (infeasible) jumps of w_ref and from cold starts, against the
KKT conditions of J-2 eq. (A1), against cold solves to a tight tolerance and against scipy;
the certified last Newton step taken without evaluating its point; and StructureMatrix, the
node's W(eta), against structure_matrix."""
import numpy as np
import pytest
from scipy.optimize import minimize

from reathm_allocation import allocation
from reathm_allocation.allocation import STATUS_CONVERGED, ForceAllocator, kkt_residual
from reathm_allocation.kinematics import StructureMatrix, structure_matrix

F_MIN, F_MAX = 1.0, 50.0
DOFS = [0, 1, 5]
# config/rigs/barge_configuration_2.yaml and config/rigs/barge_j2_crossed_8.yaml.
RIGS = {
    4: (np.array([[4.07, 3.05, 0.0], [4.07, -3.18, 0.0], [-4.07, 3.18, 0.0],
                  [-4.07, -3.05, 0.0]]),
        np.array([[0.18, 0.95, 0.0], [0.18, -0.95, 0.0], [-0.18, 0.95, 0.0],
                  [-0.18, -0.95, 0.0]])),
    8: (np.array([[8.0, -3.22, -0.025], [8.0, 3.22, 0.025], [-8.0, 3.22, -0.025],
                  [-8.0, -3.22, 0.025], [6.78, -3.25, -0.025], [6.78, 3.25, 0.025],
                  [-6.78, 3.25, -0.025], [-6.78, -3.25, 0.025]]),
        np.array([[0.175, 0.95, 0.0], [0.175, -0.95, 0.0], [-0.175, -0.95, 0.0],
                  [-0.175, 0.95, 0.0]] * 2)),
}


def slacked(**options):
    """The rigs' allocation parameters (J-2 section 4.1.4, equal slack weights)."""
    return ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, slack_weights=[1.0, 1.0, 1.0],
                          **options)


def decaying_surge(steps, sample_time=0.005):
    """Poses and w_ref of a decaying surge oscillation with some sway and yaw, at 200 Hz."""
    time = np.arange(steps) * sample_time
    decay = np.exp(-time / 15.0)
    poses = np.zeros((steps, 6))
    poses[:, 0] = 0.3 * decay * np.cos(2 * np.pi * time / 6.0)
    poses[:, 1] = 0.05 * decay * np.sin(0.3 * time)
    poses[:, 3] = 0.01 * np.sin(1.3 * time)                 # a little roll and pitch
    poses[:, 4] = 0.01 * np.cos(0.9 * time)
    poses[:, 5] = 0.05 * decay * np.sin(0.5 * time + 1.0)
    references = np.c_[-117.0 * poses[:, 0] - 5.0 * np.gradient(poses[:, 0], sample_time),
                       -20.0 * poses[:, 1] + 0.5 * np.sin(1.1 * time),
                       -10.0 * poses[:, 5] + 0.3 * np.sin(0.7 * time)]
    return poses, references


def assert_kkt(allocator, W, w_ref, solution, stationarity_bound):
    """Forces strictly inside, J-2 eq. (A1) with slack: stationarity within the bound relative
    to the multipliers' scale (1 + max |lambda|), W f + s = w_ref to 1e-9."""
    assert np.all(solution.forces > F_MIN) and np.all(solution.forces < F_MAX)
    stationarity, primal = kkt_residual(allocator, W, w_ref, solution)
    scale = 1.0 + np.max(np.abs(solution.multipliers))
    assert stationarity < stationarity_bound * scale and primal < 1e-9


@pytest.mark.parametrize("cable_count", [4, 8])
def test_warm_started_trajectory_meets_the_kkt_conditions_in_two_newton_steps(cable_count):
    exits, anchors = RIGS[cable_count]
    structure = StructureMatrix(exits, anchors, DOFS)
    allocator = slacked()
    reference = slacked(tolerance=1e-12)
    poses, references = decaying_surge(4000)
    previous = None
    iterations = []
    for index, (pose, w_ref) in enumerate(zip(poses, references)):
        W = structure(pose)
        solution = allocator.solve(W, w_ref, warm_start=previous)
        assert solution.status == STATUS_CONVERGED and solution.feasible
        assert_kkt(allocator, W, w_ref, solution, 1e-6)
        if index % 50 == 0:
            # The same minimiser of (5) as a cold solve to a tight tolerance.
            np.testing.assert_allclose(solution.forces, reference.solve(W, w_ref).forces,
                                       rtol=0, atol=1e-5)
        iterations.append(solution.iterations)
        previous = solution
    assert max(iterations[1:]) <= 2


@pytest.mark.parametrize("cable_count", [4, 8])
def test_warm_started_tight_trajectory_equals_cold_solves(cable_count):
    exits, anchors = RIGS[cable_count]
    structure = StructureMatrix(exits, anchors, DOFS)
    allocator, reference = slacked(tolerance=1e-10), slacked(tolerance=1e-12)
    poses, references = decaying_surge(1500)
    previous = None
    for index, (pose, w_ref) in enumerate(zip(poses, references)):
        W = structure(pose)
        solution = allocator.solve(W, w_ref, warm_start=previous)
        assert solution.converged and solution.iterations <= (12 if index == 0 else 3)
        if index % 25 == 0:
            cold = reference.solve(W, w_ref)
            np.testing.assert_allclose(solution.forces, cold.forces, rtol=0, atol=1e-6)
            np.testing.assert_allclose(solution.multipliers, cold.multipliers, rtol=0, atol=1e-6)
        previous = solution


@pytest.mark.parametrize("cable_count", [4, 8])
def test_random_infeasible_jumps_warm_and_cold_give_the_same_solution(cable_count):
    rng = np.random.default_rng(cable_count)
    exits, anchors = RIGS[cable_count]
    structure = StructureMatrix(exits, anchors, DOFS)
    allocator = slacked(tolerance=1e-10)
    poses, _ = decaying_surge(4000)
    previous = None
    slack_active = 0
    for _ in range(60):
        W = structure(poses[rng.integers(len(poses))])
        w_ref = rng.normal(size=3) * [80.0, 60.0, 40.0] * rng.uniform(0.0, 3.0)
        warm = allocator.solve(W, w_ref, warm_start=previous)
        cold = allocator.solve(W, w_ref)
        for solution in (warm, cold):
            # Forces at their bounds and multipliers up to ~1e3: phase 2 stops at the
            # objective's rounding floor, ~1e-5 N of stationarity.
            assert solution.status == STATUS_CONVERGED
            assert_kkt(allocator, W, w_ref, solution, 1e-6)
        np.testing.assert_allclose(warm.forces, cold.forces, rtol=0, atol=1e-6)
        np.testing.assert_allclose(warm.multipliers, cold.multipliers, rtol=0, atol=1e-6)
        np.testing.assert_allclose(warm.slack, cold.slack, rtol=0, atol=1e-6)
        slack_active += warm.slack_active
        previous = warm
    assert 10 < slack_active < 60                     # both kinds of reference were met


def test_cold_solutions_agree_with_scipy_on_the_slacked_cost():
    """min g(f) + sigma(w_ref - W f) over the box (s eliminated by the constraint) by SLSQP:
    from f_pref it finds no lower cost than ours and, where no force presses on a bound, the
    same forces; started from ours it finds no lower cost either (the cost is strictly
    convex, so ours is its minimiser)."""
    rng = np.random.default_rng(55)
    allocator = slacked(tolerance=1e-10, slack_smoothing=1e-2)   # smooth enough for SLSQP
    for trial in range(12):
        cable_count = 4 if trial % 2 else 8
        exits, anchors = RIGS[cable_count]
        pose = np.r_[rng.uniform(-0.3, 0.3, 2), 0.0, 0.0, 0.0, rng.uniform(-0.1, 0.1)]
        W = structure_matrix(pose, exits, anchors, DOFS)
        w_ref = rng.normal(size=3) * [30.0, 20.0, 10.0] * (1.0 if trial < 6 else 6.0)
        solution = allocator.solve(W, w_ref)
        assert solution.converged
        assert_kkt(allocator, W, w_ref, solution, 1e-6)
        np.testing.assert_allclose(solution.slack, w_ref - W @ solution.forces, atol=1e-9)

        def cost(forces):
            return allocator.cable_cost(forces) + allocator.slack_cost(w_ref - W @ forces)

        def gradient(forces):
            return (allocator.cable_cost_gradient(forces)
                    - W.T @ allocator.slack_cost_gradient(w_ref - W @ forces))

        margin = 1e-9 * (F_MAX - F_MIN)
        options = {"jac": gradient, "method": "SLSQP", "options": {"ftol": 1e-14, "maxiter": 2000},
                   "bounds": [(F_MIN + margin, F_MAX - margin)] * cable_count}
        ours = cost(solution.forces)
        for start in (np.full(cable_count, 10.0), solution.forces):
            best = minimize(cost, start, **options)
            assert ours <= best.fun + 1e-9 * (1.0 + abs(best.fun))
        if np.min(np.minimum(solution.forces - F_MIN, F_MAX - solution.forces)) > 1.0:
            best = minimize(cost, np.full(cable_count, 10.0), **options)
            np.testing.assert_allclose(solution.forces, best.x, rtol=0, atol=1e-4)


def test_the_certified_last_step_is_taken_without_evaluating_its_point(monkeypatch):
    """A warm-started solve of two Newton steps evaluates g + sigma twice: at the warm start
    and at the line search's trial of the first step; the second step's decrement certifies
    convergence, so the point it reaches is returned unevaluated."""
    exits, anchors = RIGS[4]
    structure = StructureMatrix(exits, anchors, DOFS)
    allocator = slacked()
    poses, references = decaying_surge(3)
    previous = allocator.solve(structure(poses[0]), references[0])
    evaluations = []
    original = allocation._SlackedWorkspace.evaluate

    def counted(workspace, point, gaps):
        evaluations.append(point.copy())
        return original(workspace, point, gaps)

    monkeypatch.setattr(allocation._SlackedWorkspace, "evaluate", counted)
    solution = allocator.solve(structure(poses[1]), references[1], warm_start=previous)
    assert solution.converged and solution.iterations == 2
    assert len(evaluations) == 2
    returned = np.concatenate((solution.forces, solution.slack))
    assert not any(np.array_equal(point, returned) for point in evaluations)
    assert_kkt(allocator, structure(poses[1]), references[1], solution, 1e-6)


@pytest.mark.parametrize("dofs", [DOFS, [3, 4], [5, 0], None])
def test_structure_matrix_rows_are_the_general_ones_in_a_c_ordered_array(dofs):
    rng = np.random.default_rng(3)
    exits, anchors = RIGS[8]
    structure = StructureMatrix(exits, anchors, dofs)
    for _ in range(20):
        pose = np.r_[rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.3, 0.3, 3)]
        W = structure(pose)
        assert W.flags.c_contiguous and W.dtype == np.float64
        np.testing.assert_allclose(W, structure_matrix(pose, exits, anchors, dofs),
                                   rtol=0, atol=1e-14)
    np.testing.assert_array_equal(structure(list(pose)), structure(pose))
