"""The rig: what is bolted to the basin and the platform, shared by every node.

Read from the ``rig.*`` parameters of a rig file (``config/rigs/*.yaml``)::

    rig:
      name: moored_barge_configuration_2
      cable_names: [winch_1, winch_2, winch_3, winch_4]
      controlled_dofs: [x, "y", yaw]        # the m DOFs of w_ref, out of x y z roll pitch yaw
                                            # (quote "y": to rcl a plain y is a boolean)
      force_min: 1.0                        # N, f_min (one value, or one per cable)
      force_max: 50.0                       # N, f_max
      safe_pretension: 10.0                 # N, held on e-stop and on bad input
      winch_1:
        exit_point: [4.07, 3.05, 0.0]       # m, p_a in {a} (thesis Table 2.3)
        anchor: [0.18, 0.95, 0.0]           # m, r^b in {b}
        drum_radius: 0.06                   # m, r_0 (J-3 eq. 2)
        drum_radius_growth: 0.0             # m/rad, k_r (J-3 eq. 2)
        spring_stiffness: 8.0               # N/rad, k_theta_r = k_theta / r (J-3 eq. 5)
        spring_offset: 0.0                  # rad, theta_0 (J-3 eq. 7)

The CANopen node id of a drive is not the rig's: it is ``can.<winch>.node_id`` of the bus file
(``config/can/*.yaml``, reathm_winch_driver.canopen_bridge).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from reathm_common.params import (
    ParameterError,
    get_float,
    get_float_array,
    get_float_per_item,
    get_positive_float,
    get_str,
    get_str_array,
)

__all__ = ["DOF_NAMES", "WinchGeometry", "Rig", "rig_from_params", "check_force_in_bounds"]

#: Names of the six pose / wrench components, in the order of eta = (p, Theta) and w.
DOF_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class WinchGeometry:
    """One cabled actuator: where its cable leaves the basin and meets the platform, and the
    nominal drum and clockspring parameters that the controller feeds forward with."""

    name: str
    exit_point: np.ndarray          # p_a, m, in {a}
    anchor: np.ndarray              # r^b, m, in {b}
    drum_radius: float              # r_0, m
    drum_radius_growth: float       # k_r, m/rad
    spring_stiffness: float         # k_theta_r, N/rad
    spring_offset: float            # theta_0, rad


@dataclass(frozen=True)
class Rig:
    """The cable-driven parallel robot: n winches acting on m controlled DOFs."""

    name: str
    winches: tuple[WinchGeometry, ...]
    controlled_dofs: tuple[int, ...]   # indices into DOF_NAMES, ascending
    force_min: np.ndarray              # f_min, N, shape (n,)
    force_max: np.ndarray              # f_max, N, shape (n,)
    safe_pretension: float             # N

    @property
    def cable_names(self) -> tuple[str, ...]:
        return tuple(winch.name for winch in self.winches)

    @property
    def cable_count(self) -> int:
        return len(self.winches)

    @property
    def exit_points(self) -> np.ndarray:
        """p_a of every cable, shape (n, 3)."""
        return np.array([winch.exit_point for winch in self.winches])

    @property
    def anchors(self) -> np.ndarray:
        """r^b of every cable, shape (n, 3)."""
        return np.array([winch.anchor for winch in self.winches])

    def winch(self, name: str) -> WinchGeometry:
        for winch in self.winches:
            if winch.name == name:
                return winch
        raise KeyError(f"rig '{self.name}' has no winch '{name}' (has {list(self.cable_names)})")


def rig_from_params(params: Mapping[str, Any]) -> Rig:
    """Build and validate the rig from flat ``rig.*`` parameters (see the module docstring)."""
    name = get_str(params, "rig.name")
    cable_names = get_str_array(params, "rig.cable_names", min_length=1)
    dof_names = get_str_array(params, "rig.controlled_dofs", min_length=1)
    unknown = [dof for dof in dof_names if dof not in DOF_NAMES]
    if unknown:
        raise ParameterError("rig.controlled_dofs",
                             f"unknown DOF {unknown}; use {list(DOF_NAMES)}")
    controlled = tuple(sorted(DOF_NAMES.index(dof) for dof in dof_names))
    if len(cable_names) <= len(controlled):
        raise ParameterError(
            "rig.cable_names",
            f"{len(cable_names)} cables cannot over-constrain {len(controlled)} DOFs (need n > m)")
    count = len(cable_names)
    force_min = np.array(get_float_per_item(params, "rig.force_min", count))
    force_max = np.array(get_float_per_item(params, "rig.force_max", count))
    if np.any(force_min <= 0.0):
        raise ParameterError("rig.force_min", "must be > 0 (a cable can only pull)")
    if np.any(force_min >= force_max):
        raise ParameterError("rig.force_max",
                             f"must exceed rig.force_min, got {force_max} vs {force_min}")
    pretension = get_float(params, "rig.safe_pretension")
    if np.any(pretension <= force_min) or np.any(pretension >= force_max):
        raise ParameterError("rig.safe_pretension",
                             f"{pretension:g} N must lie strictly inside [rig.force_min, "
                             f"rig.force_max] = [{force_min.max():g}, {force_max.min():g}] N")
    winches = []
    for cable in cable_names:
        prefix = f"rig.{cable}."
        winches.append(WinchGeometry(
            name=cable,
            exit_point=np.array(get_float_array(params, prefix + "exit_point", length=3)),
            anchor=np.array(get_float_array(params, prefix + "anchor", length=3)),
            drum_radius=get_positive_float(params, prefix + "drum_radius"),
            drum_radius_growth=get_float(params, prefix + "drum_radius_growth", 0.0),
            spring_stiffness=get_positive_float(params, prefix + "spring_stiffness"),
            spring_offset=get_float(params, prefix + "spring_offset", 0.0),
        ))
    return Rig(name=name, winches=tuple(winches), controlled_dofs=controlled,
               force_min=force_min, force_max=force_max, safe_pretension=pretension)


def check_force_in_bounds(rig: Rig, key: str, force: float | tuple[float, float],
                          cables: tuple[str, ...] | list[str] | None = None) -> None:
    """Refuse a configured force (or a range of forces ``(lowest, highest)``) that leaves the
    rig's [f_min, f_max] of any of ``cables`` (default: every cable). Raises
    :class:`ParameterError` naming ``key``.

    Cable forces never leave [f_min, f_max]: a pretension, initial tension or target force
    configured outside would be clamped at run time and the run would not be what it says.
    """
    lowest, highest = (force, force) if isinstance(force, (int, float)) else force
    names = rig.cable_names if cables is None else tuple(cables)
    for cable in names:
        if cable not in rig.cable_names:
            raise ParameterError(key, f"names cable {cable!r}, not a cable of rig '{rig.name}' "
                                      f"(has {list(rig.cable_names)})")
        index = rig.cable_names.index(cable)
        f_min, f_max = float(rig.force_min[index]), float(rig.force_max[index])
        if not f_min <= lowest <= highest <= f_max:
            span = f"{lowest:g} N" if lowest == highest else f"[{lowest:g}, {highest:g}] N"
            raise ParameterError(key, f"{span} must lie within [f_min, f_max] = [{f_min:g}, "
                                      f"{f_max:g}] N of {cable} (rig.force_min, rig.force_max)")
