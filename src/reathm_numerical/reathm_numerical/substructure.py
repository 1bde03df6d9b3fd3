"""The numerical substructure: pose in, undelayed interface load w_I out (thesis section 2.2.3).

For the moored barge (C-2) it is the horizontal linear mooring of C-2 eq. (1) plus, optionally,
the harmonic artificial environmental load omega of C-2 eq. (13):

    w_I(t, eta) = -[k_x x, k_y y, 0, 0, 0, k_psi psi]^T + omega(t).

Everything is in model scale here (Froude scaling of inputs and outputs comes later).
``NumericalSubstructure.load`` has the signature ``load(time, pose6) -> wrench6`` that
:class:`reathm_sim.basin.BasinSimulation` expects for its ideal unpartitioned twin.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from reathm_numerical.excitation import HarmonicExcitation
from reathm_numerical.mooring import LinearMooring, validate_pose

__all__ = ["NumericalSubstructure"]


@dataclass(frozen=True)
class NumericalSubstructure:
    """Mooring plus optional excitation: the load w_I that the cables must apply.

    Attributes:
        mooring: the linear mooring (C-2 eq. (1)).
        excitation: the harmonic load omega (C-2 eq. (13)), or None for none (decay tests).
    """

    mooring: LinearMooring
    excitation: HarmonicExcitation | None = None

    def load(self, time: float, pose: Sequence[float] | np.ndarray) -> np.ndarray:
        """w_I = mooring(pose) + omega(time), shape (6,): [Fx, Fy, Fz, Mx, My, Mz].

        Forces in {a} (N), moments about O^b (N m). ``time`` is the acquisition time of the
        pose sample (s). Raises ValueError for a non-finite time or a pose that is not a
        finite 6-vector.
        """
        time = float(time)
        if not math.isfinite(time):
            raise ValueError(f"time must be finite, got {time}")
        eta = validate_pose(pose)
        wrench = self.mooring.load(eta)
        if self.excitation is not None:
            wrench += self.excitation.load(time)
        return wrench
