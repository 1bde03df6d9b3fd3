"""ForceAllocator (standard version) at random configurations: the KKT conditions of J-2 eq. (A1),
bounds, warm start, the iteration-cap fallback, sensitivities against finite differences, bad
input, and forces inside [f_min, f_max] for any finite input."""
import numpy as np
import pytest

from reathm_allocation.allocation import (
    STATUS_CONVERGED,
    STATUS_ITERATION_LIMIT,
    STATUS_SINGULAR,
    AllocationInputError,
    ForceAllocator,
    kkt_residual,
)
from reathm_allocation.baselines import SlsqpAllocator
from reathm_allocation.kinematics import structure_matrix, structure_matrix_with_derivatives
from reathm_allocation.sensitivity import SensitivityError, allocation_sensitivities

F_MIN, F_MAX = 1.0, 50.0


def random_configuration(rng, cable_count, dof_count):
    """Exit points around the basin, anchors on the platform, a pose near the centre."""
    if dof_count == 3:
        angles = (np.linspace(0, 2 * np.pi, cable_count, endpoint=False)
                  + rng.uniform(-0.3, 0.3, cable_count))
        radius = rng.uniform(3.0, 5.0)
        exit_points = np.c_[radius * np.cos(angles), radius * np.sin(angles),
                            np.zeros(cable_count)]
        anchor_angles = angles + rng.uniform(-0.6, 0.6, cable_count)
        anchors = np.c_[0.4 * np.cos(anchor_angles), 0.3 * np.sin(anchor_angles),
                        np.zeros(cable_count)]
        controlled = [0, 1, 5]
        pose = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), 0, 0, 0,
                         rng.uniform(-0.2, 0.2)])
    else:
        corners = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)],
                           float)
        exit_points = (corners[:cable_count] * [4.0, 3.5, 2.0]
                       + rng.uniform(-0.3, 0.3, (cable_count, 3)))
        anchors = corners[rng.permutation(8)[:cable_count]] * [0.4, 0.3, 0.2]
        controlled = list(range(6))
        pose = np.concatenate([rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.15, 0.15, 3)])
    return pose, exit_points, anchors, controlled


def random_feasible_problem(rng, cable_count, dof_count):
    pose, exit_points, anchors, controlled = random_configuration(rng, cable_count, dof_count)
    W = structure_matrix(pose, exit_points, anchors, controlled)
    w_ref = W @ rng.uniform(3.0, 45.0, cable_count)        # inside the feasible wrench set
    return W, w_ref


CASES = [(n, 3) for n in range(4, 9)] + [(7, 6), (8, 6)]


@pytest.mark.parametrize("cable_count, dof_count", CASES)
def test_kkt_conditions_hold_at_random_configurations(cable_count, dof_count):
    rng = np.random.default_rng(100 * cable_count + dof_count)
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, tolerance=1e-8)
    for _ in range(20):
        W, w_ref = random_feasible_problem(rng, cable_count, dof_count)
        solution = allocator.solve(W, w_ref)
        assert solution.status == STATUS_CONVERGED and solution.converged and solution.feasible
        assert not solution.slack_active and np.all(solution.slack == 0.0)
        stationarity, primal = kkt_residual(allocator, W, w_ref, solution)
        assert stationarity < 1e-8
        assert primal < 1e-9 and np.max(np.abs(solution.load_error)) < 1e-9
        assert np.all(solution.forces > F_MIN) and np.all(solution.forces < F_MAX)
        # Second-order condition holds trivially (diagonal H > 0); the KKT point is the optimum:
        # no feasible direction in null(W) decreases g.
        null_space = np.linalg.svd(W)[2][dof_count:]
        for direction in null_space:
            for step in (1e-3, -1e-3):
                assert (allocator.cable_cost(solution.forces + step * direction)
                        >= solution.cost - 1e-12)


def test_solution_agrees_with_scipy_slsqp_on_the_same_cost():
    rng = np.random.default_rng(7)
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, tolerance=1e-10)
    reference = SlsqpAllocator(allocator, tolerance=1e-14)
    for cable_count, dof_count in [(4, 3), (6, 3), (8, 6)]:
        W, w_ref = random_feasible_problem(rng, cable_count, dof_count)
        ours = allocator.solve(W, w_ref)
        theirs = reference.solve(W, w_ref, warm_start=ours.forces + 0.5)
        assert theirs.feasible
        assert allocator.cable_cost(ours.forces) <= allocator.cable_cost(theirs.forces) + 1e-10
        np.testing.assert_allclose(ours.forces, theirs.forces, atol=2e-3)


def test_per_cable_parameters_and_warm_start_give_the_cold_solution():
    rng = np.random.default_rng(3)
    W, w_ref = random_feasible_problem(rng, 6, 3)
    allocator = ForceAllocator(np.full(6, 1.0), np.linspace(40, 60, 6), np.linspace(8, 14, 6),
                               np.linspace(15, 25, 6), np.full(6, 0.1), np.linspace(0.05, 0.2, 6),
                               tolerance=1e-10)
    cold = allocator.solve(W, w_ref)
    stationarity, _ = kkt_residual(allocator, W, w_ref, cold)
    assert cold.converged and stationarity < 1e-9
    previous = allocator.solve(W, w_ref * 0.9)
    warm = allocator.solve(W, w_ref, warm_start=previous)
    np.testing.assert_allclose(warm.forces, cold.forces, atol=1e-8)
    assert warm.iterations < cold.iterations
    from_array = allocator.solve(W, w_ref,
                                 warm_start=np.full(6, 100.0))   # pushed inside the bounds
    np.testing.assert_allclose(from_array.forces, cold.forces, atol=1e-8)
    with pytest.raises(AllocationInputError, match="n = 6"):
        allocator.solve(np.ones((3, 5)), np.zeros(3))


def test_iteration_cap_returns_the_last_interior_iterate_flagged_not_converged():
    rng = np.random.default_rng(5)
    W, w_ref = random_feasible_problem(rng, 5, 3)
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1)
    cold = allocator.solve(W, w_ref)
    assert cold.converged and cold.iterations > 2
    capped_allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, max_iterations=2)
    capped = capped_allocator.solve(W, w_ref)
    assert capped.status == STATUS_ITERATION_LIMIT and not capped.converged
    assert capped.iterations == 2
    assert np.all(capped.forces > F_MIN) and np.all(capped.forces < F_MAX)
    # The fallback is the last iterate: the two-step iterate, which is no worse than after one.
    one_step = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, max_iterations=1).solve(W, w_ref)
    start = np.full(5, 10.0)
    assert (np.linalg.norm(capped.forces - cold.forces)
            < np.linalg.norm(one_step.forces - cold.forces)
            < np.linalg.norm(start - cold.forces))
    assert capped.feasible == (capped.load_error_norm <= capped_allocator.load_tolerance)
    # Warm-started from the fallback, the uncapped solver finishes the job.
    resumed = allocator.solve(W, w_ref, warm_start=capped)
    assert resumed.converged and resumed.iterations < cold.iterations
    np.testing.assert_allclose(resumed.forces, cold.forces, atol=1e-6)


def test_infeasible_reference_gives_a_flagged_bounded_fallback():
    rng = np.random.default_rng(6)
    W, w_ref = random_feasible_problem(rng, 4, 3)
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, max_iterations=40)
    solution = allocator.solve(W, 50.0 * w_ref)
    assert not solution.converged and not solution.feasible
    assert solution.status in ("iteration_limit", "stalled")
    assert np.all(solution.forces > F_MIN) and np.all(solution.forces < F_MAX)


@pytest.mark.parametrize("cable_count, dof_count", [(4, 3), (8, 6)])
def test_sensitivities_match_finite_differences(cable_count, dof_count):
    rng = np.random.default_rng(cable_count)
    pose, exit_points, anchors, controlled = random_configuration(rng, cable_count, dof_count)
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, tolerance=1e-12)
    W, derivatives = structure_matrix_with_derivatives(pose, exit_points, anchors, controlled)
    w_ref = W @ rng.uniform(5.0, 40.0, cable_count)
    solution = allocator.solve(W, w_ref)
    sensitivities = allocation_sensitivities(allocator, solution, W, derivatives)
    step = 1e-5
    for j in range(dof_count):
        e = np.zeros(dof_count)
        e[j] = step
        numeric = ((allocator.solve(W, w_ref + e).forces - allocator.solve(W, w_ref - e).forces)
                   / (2 * step))
        np.testing.assert_allclose(sensitivities.wrench[:, j], numeric, atol=1e-5)
    for j, dof in enumerate(controlled):
        e = np.zeros(6)
        e[dof] = step
        plus = allocator.solve(structure_matrix(pose + e, exit_points, anchors, controlled),
                               w_ref).forces
        minus = allocator.solve(structure_matrix(pose - e, exit_points, anchors, controlled),
                                w_ref).forces
        np.testing.assert_allclose(sensitivities.pose[:, j], (plus - minus) / (2 * step),
                                   atol=1e-4)
    np.testing.assert_allclose(W @ sensitivities.wrench, np.eye(dof_count), atol=1e-10)


def test_sensitivities_refuse_a_non_converged_solution():
    rng = np.random.default_rng(9)
    W, w_ref = random_feasible_problem(rng, 4, 3)
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, max_iterations=1)
    solution = allocator.solve(W, 5.0 * w_ref)
    assert not solution.converged
    with pytest.raises(SensitivityError, match="KKT point"):
        allocation_sensitivities(allocator, solution, W)


@pytest.mark.parametrize("W, w_ref, message", [
    (np.full((3, 4), np.nan), np.zeros(3), "W contains non-finite"),
    (np.ones((3, 4)), np.array([0.0, np.inf, 0.0]), "w_ref contains non-finite"),
    (np.ones((3, 3)), np.zeros(3), "n > m"),
    (np.ones((4, 3)), np.zeros(4), "n > m"),
    (np.ones(4), np.zeros(1), "2-D"),
    (np.ones((3, 4)), np.zeros(2), r"w_ref must have shape \(3,\)"),
])
def test_bad_solve_input_raises_naming_what_is_wrong(W, w_ref, message):
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1)
    with pytest.raises(AllocationInputError, match=message):
        allocator.solve(W, w_ref)


@pytest.mark.parametrize("arguments, message", [
    ((5.0, 5.0, 5.0, 20.0, 0.1, 0.1), "f_min must be < f_max"),
    ((6.0, 5.0, 5.5, 20.0, 0.1, 0.1), "f_min must be < f_max"),
    ((1.0, 50.0, 60.0, 20.0, 0.1, 0.1), "f_pref"),
    ((1.0, 50.0, 10.0, 0.0, 0.1, 0.1), "alpha must be > 0"),
    ((1.0, 50.0, 10.0, 20.0, -0.1, 0.1), "c1 must be > 0"),
    ((1.0, 50.0, 10.0, 20.0, 0.1, np.nan), "c2 must be finite"),
    (([1.0, 1.0], [50.0, 50.0, 50.0], 10.0, 20.0, 0.1, 0.1), "common length"),
])
def test_bad_allocator_parameters_raise(arguments, message):
    with pytest.raises(AllocationInputError, match=message):
        ForceAllocator(*arguments)
    with pytest.raises(AllocationInputError, match="warm_start"):
        ForceAllocator(1.0, 50.0, 10.0, 20.0, 0.1, 0.1).solve(np.ones((1, 2)), [0.0],
                                                              warm_start=[1.0])


@pytest.mark.parametrize("slacked", [False, True], ids=["standard", "slacked"])
def test_forces_stay_inside_the_bounds_for_any_finite_input(slacked):
    rng = np.random.default_rng(42)
    weights = [1.0, 1.0, 0.5] if slacked else None
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, slack_weights=weights,
                               max_iterations=30)
    previous = None
    for trial in range(150):
        cable_count = int(rng.integers(4, 9))
        W = rng.normal(size=(3, cable_count)) * 10.0 ** rng.uniform(-4, 4)
        w_ref = rng.normal(size=3) * 10.0 ** rng.uniform(-3, 8)
        if trial % 10 == 0:
            W[rng.integers(3)] = 0.0                      # rank deficient
        if trial % 15 == 0:
            W *= 1e150                                     # finite, but overflows in products
        warm = (previous if previous is not None and previous.forces.shape == (cable_count,)
                else None)
        solution = allocator.solve(W, w_ref, warm_start=warm)
        assert np.all(np.isfinite(solution.forces))
        assert np.all(solution.forces >= F_MIN) and np.all(solution.forces <= F_MAX)
        assert isinstance(solution.status, str) and solution.iterations <= 30
        previous = solution


@pytest.mark.parametrize("slacked", [False, True])
def test_every_newton_step_solves_the_schur_system_with_lapack_dposv(monkeypatch, slacked):
    """Both versions solve W H^-1 W^T mu = rhs by LAPACK's Cholesky dposv (scipy, a pinned
    dependency): no other solver stands behind it."""
    import scipy.linalg.lapack

    from reathm_allocation import allocation
    assert allocation.dposv is scipy.linalg.lapack.dposv
    calls = []

    def counted(matrix, rhs):
        calls.append(matrix.shape)
        return scipy.linalg.lapack.dposv(matrix, rhs)

    monkeypatch.setattr(allocation, "dposv", counted)
    rng = np.random.default_rng(7)
    W, w_ref = random_feasible_problem(rng, 5, 3)
    options = {"slack_weights": [1.0, 1.0, 0.1]} if slacked else {}
    solution = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1, **options).solve(W, w_ref)
    assert solution.converged
    assert len(calls) >= solution.iterations >= 1 and set(calls) == {(3, 3)}


def test_a_rank_deficient_structure_matrix_is_reported_singular():
    """dposv's info != 0 (W H^-1 W^T not positive definite): no solution is claimed, the
    forces stay inside the bounds."""
    W = np.array([[1.0, 0.5, -1.0, -0.5], [1.0, 0.5, -1.0, -0.5], [0.2, -0.1, 0.3, -0.4]])
    solution = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1).solve(W, np.zeros(3))
    assert solution.status == STATUS_SINGULAR and not solution.converged
    assert np.all(solution.forces > F_MIN) and np.all(solution.forces < F_MAX)
