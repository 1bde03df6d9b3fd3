"""Build a ForceAllocator from flat ROS 2 parameters (``allocation.*``) and the rig.

Parameters (values per cable may be one number or a list of n numbers)::

    allocation:
      preferred_force: 10.0        # N, f_0 of J-2 eq. (5), within [rig.force_min, rig.force_max]
      alpha: 20.0                  # N, alpha of eq. (5), > 0
      c1: 0.1                      # barrier weight at f_min, > 0
      c2: 0.1                      # barrier weight at f_max, > 0
      max_iterations: 50           # Newton step cap (optional, default 50), at most 1000
      tolerance: 1.0e-6            # scaled Newton decrement at the solution (optional, default
                                   # 1e-6), in (0, 1e-3]: a larger one accepts a far point
      load_tolerance: 1.0e-3       # N / N m, max |W f - w_ref| counted as feasible (optional,
                                   # 1e-3)
      slack:
        enabled: false             # slacked version (optional, default false)
        weights: [1.0, 1.0, 0.1]   # kappa per controlled DOF (rig.controlled_dofs order), > 0
        quadratic: 1.0             # q (optional, default 1)
        linear: 10.0               # c (optional, default 10): no slack while
                                   # |lambda_j| < kappa_j c
        smoothing: 1.0e-6          # eps (optional, default 1e-6, (N or N m)^2): error scale
                                   # sqrt(eps)

The force bounds are the rig's (``rig.force_min``, ``rig.force_max``); they must be at least
1e-6 x max(|f_min|, |f_max|) apart (MIN_RELATIVE_FORCE_RANGE: a strict interior must exist in
floating point). Every problem raises reathm_common.params.ParameterError naming the dotted key.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from reathm_common.params import (
    ParameterError,
    get_bool,
    get_float_per_item,
    get_int,
    get_positive_float,
    note_known,
)
from reathm_common.rig import Rig, rig_from_params

from reathm_allocation.allocation import (
    MIN_RELATIVE_FORCE_RANGE,
    ForceAllocator,
    minimum_force_range,
)

__all__ = ["allocator_from_params", "MAX_TOLERANCE"]

#: Largest ``allocation.tolerance`` (scaled Newton decrement, dimensionless).
MAX_TOLERANCE = 1e-3


def allocator_from_params(params: Mapping[str, Any], rig: Rig | None = None) -> ForceAllocator:
    """The ForceAllocator configured by ``allocation.*`` with bounds from ``rig`` (built from the
    same ``params`` via reathm_common.rig.rig_from_params when not given)."""
    if rig is None:
        rig = rig_from_params(params)
    cable_count = rig.cable_count
    dof_count = len(rig.controlled_dofs)

    narrowest = minimum_force_range(rig.force_min, rig.force_max)
    too_narrow = rig.force_max - rig.force_min < narrowest
    if np.any(too_narrow):
        index = int(np.argmax(too_narrow))
        raise ParameterError(
            "rig.force_max",
            f"must exceed rig.force_min by at least {MIN_RELATIVE_FORCE_RANGE:g} x "
            f"max(|f_min|, |f_max|) = {narrowest[index]:.3g} N for the allocator's strict "
            f"interior, got [{float(rig.force_min[index])!r}, {float(rig.force_max[index])!r}] N "
            f"for {rig.cable_names[index]}")
    preferred = np.array(get_float_per_item(params, "allocation.preferred_force", cable_count))
    if np.any(preferred <= rig.force_min) or np.any(preferred >= rig.force_max):
        raise ParameterError(
            "allocation.preferred_force",
            f"must lie strictly inside [rig.force_min, rig.force_max] = "
            f"[{rig.force_min.tolist()}, {rig.force_max.tolist()}], got {preferred.tolist()}")
    alpha = np.array(get_float_per_item(params, "allocation.alpha", cable_count, positive=True))
    c1 = np.array(get_float_per_item(params, "allocation.c1", cable_count, positive=True))
    c2 = np.array(get_float_per_item(params, "allocation.c2", cable_count, positive=True))
    max_iterations = get_int(params, "allocation.max_iterations", 50, minimum=1, maximum=1000)
    tolerance = get_positive_float(params, "allocation.tolerance", 1e-6)
    if tolerance > MAX_TOLERANCE:
        raise ParameterError("allocation.tolerance",
                             f"must be <= {MAX_TOLERANCE:g}, got {tolerance:g}")
    load_tolerance = get_positive_float(params, "allocation.load_tolerance", 1e-3)

    slack_weights = None
    slack_options: dict[str, float] = {}
    note_known(params, [f"allocation.slack.{key}"
                        for key in ("weights", "quadratic", "linear", "smoothing")])
    if get_bool(params, "allocation.slack.enabled", False):
        slack_weights = np.array(get_float_per_item(params, "allocation.slack.weights", dof_count,
                                                    positive=True))
        # Unset keys keep the ForceAllocator defaults (q = 1, c = 10, eps = 1e-6).
        for key, option in (("quadratic", "slack_quadratic"), ("linear", "slack_linear"),
                            ("smoothing", "slack_smoothing")):
            if f"allocation.slack.{key}" in params:
                slack_options[option] = get_positive_float(params, f"allocation.slack.{key}")
    return ForceAllocator(rig.force_min, rig.force_max, preferred, alpha, c1, c2,
                          slack_weights=slack_weights, max_iterations=max_iterations,
                          tolerance=tolerance, load_tolerance=load_tolerance, **slack_options)
