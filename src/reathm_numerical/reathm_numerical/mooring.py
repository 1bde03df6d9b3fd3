"""Linear horizontal mooring model of the moored barge (C-2 eq. (1)).

C-2 eq. (1):  F_t = -[k_x x, k_y y, k_psi psi]^T + omega,

a linear approximation of a horizontal mooring in surge, sway and yaw. This module implements
the stiffness part; the artificial environmental load omega comes from
:mod:`reathm_numerical.excitation` and the two are summed in
:class:`reathm_numerical.linear_model.LinearMooringModel`.

Frames follow thesis section 2.2.3: the pose eta = (x, y, z, roll, pitch, yaw) of {b} in {a};
the returned wrench [Fx, Fy, Fz, Mx, My, Mz] has its forces in {a} and its moments about O^b,
exactly the convention of w = W(eta) f (eq. 2.4), so it can be handed to force allocation as is.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["wrap_angle", "LinearMooring", "validate_pose"]


def wrap_angle(angle: float) -> float:
    """Wrap an angle to S_1 = [-pi, pi) (thesis section 2.2.3)."""
    wrapped = math.fmod(angle + math.pi, 2.0 * math.pi)
    if wrapped < 0.0:
        wrapped += 2.0 * math.pi
    return wrapped - math.pi


def validate_six(values: Sequence[float] | np.ndarray, name: str, components: str) -> np.ndarray:
    """Return ``values`` as a finite float array of shape (6,) = ``components``, or raise
    ValueError naming ``name``."""
    array = np.asarray(values, dtype=float)
    if array.shape != (6,):
        raise ValueError(f"{name} must have shape (6,) = {components}, "
                         f"got shape {array.shape}")
    if not all(map(math.isfinite, array.tolist())):   # ~4x np.isfinite(..).all() on 6 values
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return array


def validate_pose(pose: Sequence[float] | np.ndarray, name: str = "pose") -> np.ndarray:
    """Return ``pose`` as a float array of shape (6,), or raise ValueError naming ``name``."""
    return validate_six(pose, name, "(x, y, z, roll, pitch, yaw)")


@dataclass(frozen=True)
class LinearMooring:
    """Linear horizontal mooring, C-2 eq. (1) without omega: F = -[k_x x, k_y y, k_psi psi].

    Attributes:
        stiffness: (k_x [N/m], k_y [N/m], k_psi [N m/rad]), each finite and >= 0.

    The mooring equilibrium is the origin of {a} with zero heading; yaw is wrapped to
    [-pi, pi) before the stiffness is applied, so a heading of 350 deg restores towards
    -10 deg, not towards -350 deg.
    """

    stiffness: tuple[float, float, float]

    def __post_init__(self) -> None:
        values = tuple(float(value) for value in np.asarray(self.stiffness, dtype=float).ravel())
        if len(values) != 3:
            raise ValueError(f"stiffness must be (k_x, k_y, k_psi), got {len(values)} values")
        for name, value in zip(("k_x", "k_y", "k_psi"), values):
            if not math.isfinite(value) or value < 0.0:
                raise ValueError(f"stiffness {name} must be finite and >= 0, got {value}")
        object.__setattr__(self, "stiffness", values)

    def load(self, pose: Sequence[float] | np.ndarray) -> np.ndarray:
        """The mooring wrench [Fx, Fy, 0, 0, 0, Mz] of C-2 eq. (1) at ``pose`` (shape (6,)).

        Forces in {a} (N), yaw moment about O^b (N m); roll, pitch and heave get zero.
        Raises ValueError for a pose of the wrong shape or with non-finite entries.
        """
        eta = validate_pose(pose)
        k_x, k_y, k_psi = self.stiffness
        wrench = np.zeros(6)
        wrench[0] = -k_x * eta[0]
        wrench[1] = -k_y * eta[1]
        wrench[5] = -k_psi * wrap_angle(float(eta[5]))
        return wrench
