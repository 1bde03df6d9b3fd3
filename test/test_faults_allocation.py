"""Hostile input to the force allocator (J-2 eq. (5)): structure matrices with huge finite
entries, and force ranges too narrow for a strict interior in floating point.

* ``feasible`` means every |W f - w_ref|_j is within max(load_tolerance,
  RELATIVE_LOAD_TOLERANCE x (sum_i |W_ji f_i| + |w_ref_j|)), and ``converged`` is never
  claimed for a point that misses its constraint that way (status "singular" instead);
* bounds narrower than MIN_RELATIVE_FORCE_RANGE x max(|f_min|, |f_max|) are refused, by the
  allocator (AllocationInputError) and at start-up (ParameterError naming rig.force_max, with
  the minimum width); at the narrowest accepted range no returned force equals a bound.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from reathm_common.params import ParameterError

from reathm_allocation.allocation import (
    MIN_RELATIVE_FORCE_RANGE,
    RELATIVE_LOAD_TOLERANCE,
    STATUS_CONVERGED,
    AllocationInputError,
    ForceAllocator,
    minimum_force_range,
)
from reathm_allocation.config import allocator_from_params
from reathm_allocation.kinematics import structure_matrix
from test_allocation_config import parameters
from test_allocation_kkt import random_configuration

F_MIN, F_MAX = 1.0, 50.0
LOAD_TOLERANCE = 1e-3


def _allowed(W, w_ref, forces):
    return np.maximum(LOAD_TOLERANCE, RELATIVE_LOAD_TOLERANCE
                      * (np.abs(W) @ np.abs(forces) + np.abs(w_ref)))


def _problem(rng, scale_exponents):
    cable_count = int(rng.integers(4, 9))
    pose, exit_points, anchors, controlled = random_configuration(rng, cable_count, 3)
    W = structure_matrix(pose, exit_points, anchors, controlled)
    W = W * 10.0 ** rng.uniform(*scale_exponents)
    if rng.random() < 0.5:
        w_ref = W @ rng.uniform(3.0, 45.0, cable_count)          # feasible
    else:
        w_ref = rng.normal(size=3) * 10.0 ** rng.uniform(0.0, 300.0)
    return W, w_ref


@pytest.mark.parametrize("slacked", [False, True], ids=["standard", "slacked"])
def test_huge_structure_matrices_never_claim_a_wrench_they_miss(slacked):
    """W entries of 1e90 to 1e300 (the earlier allocator said converged and feasible with a
    wrench error of 1e301 in about a quarter of such solves)."""
    rng = np.random.default_rng(9 if slacked else 10)
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1,
                               slack_weights=[1.0, 1.0, 0.5] if slacked else None)
    claims = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # the input's own overflow
        for _ in range(600):
            W, w_ref = _problem(rng, (90.0, 300.0))
            if not np.all(np.isfinite(w_ref)):
                continue
            solution = allocator.solve(W, w_ref)
            assert np.all(solution.forces > F_MIN) and np.all(solution.forces < F_MAX)
            allowed = _allowed(W, w_ref, solution.forces)
            error = np.abs(W @ solution.forces - w_ref)
            if solution.feasible:
                claims += 1
                assert np.all(error <= allowed)
            if solution.converged:
                assert solution.status == STATUS_CONVERGED
                met = np.abs(W @ solution.forces + solution.slack - w_ref)
                assert np.all(met <= allowed)
                assert slacked or solution.feasible
            assert solution.slack_active == (slacked and not solution.feasible)
    assert claims > 50                 # huge but well-solved problems are still recognised


def test_wrench_scale_only_matters_beyond_the_absolute_tolerance():
    """Healthy wrenches (below load_tolerance / RELATIVE_LOAD_TOLERANCE) keep the absolute
    load_tolerance: an error just above it is infeasible."""
    allocator = ForceAllocator(F_MIN, F_MAX, 10.0, 20.0, 0.1, 0.1)
    rng = np.random.default_rng(3)
    pose, exit_points, anchors, controlled = random_configuration(rng, 6, 3)
    W = structure_matrix(pose, exit_points, anchors, controlled)
    w_ref = W @ np.full(6, 30.0) * 1e3                     # 1e4 N: far outside the force range
    solution = allocator.solve(W, w_ref)
    assert not solution.converged
    assert np.abs(solution.load_error).max() > LOAD_TOLERANCE and not solution.feasible
    assert np.all(_allowed(W, w_ref, solution.forces) == LOAD_TOLERANCE)


def test_bounds_narrower_than_float_spacing_allows_are_refused():
    minimum = r"at least 1e-06 x max\(\|f_min\|, \|f_max\|\)"
    with pytest.raises(AllocationInputError, match=minimum):
        ForceAllocator(78.0, 78.0 + 2e-6, 78.0 + 1e-6, 20.0, 0.1, 0.1,
                       slack_weights=[1.0, 1.0, 0.5])
    with pytest.raises(AllocationInputError, match="7.8e-05 N"):
        ForceAllocator([1.0, 78.0], [50.0, 78.00005], 10.0, 20.0, 0.1, 0.1)


def test_narrow_rig_bounds_fail_at_start_up_naming_the_key_and_the_minimum():
    params = parameters(**{"rig.force_min": 78.0, "rig.force_max": 78.000002,
                           "rig.safe_pretension": 78.000001,
                           "allocation.preferred_force": 78.000001})
    with pytest.raises(ParameterError) as raised:
        allocator_from_params(params)
    assert raised.value.key == "rig.force_max"
    assert "7.8e-05 N" in str(raised.value) and "rig.force_min" in str(raised.value)
    params = parameters(**{"rig.force_min": 78.0, "rig.force_max": 78.0001,
                           "rig.safe_pretension": 78.00005,
                           "allocation.preferred_force": 78.00005})
    assert allocator_from_params(params).solve(np.eye(1, 4), [78.00005]).converged


@pytest.mark.parametrize("magnitude", [1e-3, 1.0, 78.0, 1e6])
@pytest.mark.parametrize("slacked", [False, True], ids=["standard", "slacked"])
def test_no_returned_force_ever_equals_a_bound_at_the_narrowest_range(magnitude, slacked):
    """Feasible, infeasible and absurd references at the narrowest accepted range: every force
    strictly inside, so the barrier cost of eq. (5) stays finite."""
    force_min = magnitude
    force_max = force_min * (1.0 + 1.01 * MIN_RELATIVE_FORCE_RANGE)
    assert force_max - force_min < 1.02 * float(minimum_force_range(force_min, force_max))
    allocator = ForceAllocator(force_min, force_max, 0.5 * (force_min + force_max), 20.0,
                               0.1, 0.1, slack_weights=[1.0, 1.0, 0.5] if slacked else None)
    rng = np.random.default_rng(int(magnitude * 1000) % 1000 + slacked)
    previous = None
    for trial in range(150):
        cable_count = int(rng.integers(4, 9))
        pose, exit_points, anchors, controlled = random_configuration(rng, cable_count, 3)
        W = structure_matrix(pose, exit_points, anchors, controlled)
        w_ref = W @ rng.uniform(force_min, force_max, cable_count) * rng.choice([1.0, 3.0, -2.0])
        if trial % 7 == 0:
            w_ref = rng.normal(size=3) * 10.0 ** rng.uniform(-3, 8)
        fits = previous is not None and previous.forces.shape == (cable_count,)
        solution = allocator.solve(W, w_ref, warm_start=previous if fits else None)
        assert np.all(solution.forces > force_min) and np.all(solution.forces < force_max)
        assert np.isfinite(solution.cost)
        previous = solution


@pytest.mark.parametrize("magnitude", [1e-300, 1e-3, 1.0, 78.0, 1e6, 1e150])
def test_the_clamp_of_returned_forces_is_strictly_inside_the_bounds(magnitude):
    """Every returned force passes a final clamp to [interior_min, interior_max]; at the
    narrowest accepted range these are still at least one float step inside the bounds."""
    force_min = magnitude
    force_max = force_min * (1.0 + 1.01 * MIN_RELATIVE_FORCE_RANGE)
    allocator = ForceAllocator(force_min, force_max, 0.5 * (force_min + force_max), 20.0, 0.1, 0.1)
    cables = allocator.cable_parameters(5)
    assert np.all(cables.interior_min > force_min) and np.all(cables.interior_max < force_max)
    assert np.all(cables.interior_min < cables.interior_max)
    assert np.all(np.isfinite(allocator.cable_cost(cables.interior_min)))
