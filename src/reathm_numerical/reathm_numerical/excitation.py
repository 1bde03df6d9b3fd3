"""Harmonic artificial environmental load omega of C-2 eq. (13).

C-2 eq. (13):
    omega(t) = [sin(2 pi w0 t + phi_1), sin(1.8 pi w0 t + phi_2), sin(1.2 pi w0 t + phi_3)]^T

in surge force, sway force and yaw moment, added to the linear mooring load (C-2 eq. (1)).
The paper writes unit amplitudes; here each component has its own amplitude a_i, so that
omega_i = a_i sin(c_i pi w0 t + phi_i) with (c_1, c_2, c_3) = (2, 1.8, 1.2). w0 is in Hz
(the surge component then has frequency w0, sway 0.9 w0 and yaw 0.6 w0).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["HarmonicExcitation", "FREQUENCY_FACTORS"]

#: The factors c_i of C-2 eq. (13): omega_i = a_i sin(c_i pi w0 t + phi_i).
FREQUENCY_FACTORS = (2.0, 1.8, 1.2)


def _triple(name: str, values: Sequence[float]) -> tuple[float, float, float]:
    array = np.asarray(values, dtype=float).ravel()
    if array.shape != (3,):
        raise ValueError(f"{name} must have 3 values (surge, sway, yaw), got {array.size}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite, got {array.tolist()}")
    return (float(array[0]), float(array[1]), float(array[2]))


@dataclass(frozen=True)
class HarmonicExcitation:
    """C-2 eq. (13) with amplitudes.

    Attributes:
        frequency: w0, Hz, finite and > 0.
        amplitude: (a_x [N], a_y [N], a_psi [N m]).
        phase: (phi_1, phi_2, phi_3), rad.
    """

    frequency: float
    amplitude: tuple[float, float, float] = (1.0, 1.0, 1.0)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        frequency = float(self.frequency)
        if not math.isfinite(frequency) or frequency <= 0.0:
            raise ValueError(f"frequency must be finite and > 0 Hz, got {self.frequency}")
        object.__setattr__(self, "frequency", frequency)
        object.__setattr__(self, "amplitude", _triple("amplitude", self.amplitude))
        object.__setattr__(self, "phase", _triple("phase", self.phase))

    def load(self, time: float) -> np.ndarray:
        """omega(t) as a wrench [Fx, Fy, 0, 0, 0, Mz] (forces in {a}, moment about O^b)."""
        time = float(time)
        if not math.isfinite(time):
            raise ValueError(f"time must be finite, got {time}")
        wrench = np.zeros(6)
        for dof, factor, amplitude, phase in zip((0, 1, 5), FREQUENCY_FACTORS,
                                                 self.amplitude, self.phase):
            wrench[dof] = amplitude * math.sin(factor * math.pi * self.frequency * time + phase)
        return wrench
