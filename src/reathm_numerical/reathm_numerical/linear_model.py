"""The moored barge's numerical substructure of C-2: the linear horizontal mooring of C-2
eq. (1) plus, optionally, the harmonic artificial environmental load omega of C-2 eq. (13):

    w_I(t, eta) = -[k_x x, k_y y, 0, 0, 0, k_psi psi]^T + omega(t).

It is the first implementation of :class:`reathm_numerical.substructure.SubstructureModel`
(conventions and the time-step contract are there). The load depends only on the time and the
pose of each call: the velocity is checked and ignored, there is nothing to integrate, and the
model's only state is its clock (the time of the last call, which enforces the contract), so
a checkpoint is that time.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from reathm_numerical.excitation import HarmonicExcitation
from reathm_numerical.mooring import LinearMooring, validate_pose
from reathm_numerical.substructure import validate_time, validate_velocity

__all__ = ["LinearMooringModel", "LinearMooringCheckpoint"]


@dataclass(frozen=True)
class LinearMooringCheckpoint:
    """The state of a :class:`LinearMooringModel`: the time of its last call (None before
    ``start``)."""

    time: float | None


class LinearMooringModel:
    """C-2 eq. (1) with the optional omega of C-2 eq. (13), as a :class:`SubstructureModel`.

    Args:
        mooring: the linear mooring (C-2 eq. (1)).
        excitation: the harmonic load omega (C-2 eq. (13)), or None for none (decay tests).
    """

    def __init__(self, mooring: LinearMooring, excitation: HarmonicExcitation | None = None):
        if not isinstance(mooring, LinearMooring):
            raise TypeError(f"mooring must be a LinearMooring, got {type(mooring).__name__}")
        if excitation is not None and not isinstance(excitation, HarmonicExcitation):
            raise TypeError(f"excitation must be a HarmonicExcitation or None, "
                            f"got {type(excitation).__name__}")
        self.mooring = mooring
        self.excitation = excitation
        self._time: float | None = None

    def __repr__(self) -> str:
        return f"LinearMooringModel(mooring={self.mooring!r}, excitation={self.excitation!r})"

    @property
    def time(self) -> float | None:
        """The time of the last ``start`` or ``step``, s (None before ``start``)."""
        return self._time

    def start(self, time: float, pose: Sequence[float] | np.ndarray,
              velocity: Sequence[float] | np.ndarray) -> None:
        """Start (or restart) the clock at ``time``; the pose and velocity are only checked."""
        time = validate_time(time)
        validate_pose(pose)
        validate_velocity(velocity)
        self._time = time

    def step(self, time: float, pose: Sequence[float] | np.ndarray,
             velocity: Sequence[float] | np.ndarray) -> np.ndarray:
        """w_I = mooring(pose) + omega(time), shape (6,): [Fx, Fy, 0, 0, 0, Mz].

        Forces in {a} (N), yaw moment about O^b (N m). Raises ValueError for a non-finite
        time, a time before the previous call, or a pose or velocity that is not a finite
        6-vector; RuntimeError before :meth:`start`.
        """
        time = validate_time(time)
        if self._time is None:
            raise RuntimeError("step() before start(): start the model at the first pose")
        if time < self._time:
            raise ValueError(f"time {time!r} s is before the model's time {self._time!r} s "
                             f"(only restore() goes back)")
        validate_velocity(velocity)
        wrench = self.mooring.load(pose)   # checks the pose
        if self.excitation is not None:
            wrench += self.excitation.load(time)
        self._time = time
        return wrench

    def checkpoint(self) -> LinearMooringCheckpoint:
        """The model's state: its clock."""
        return LinearMooringCheckpoint(self._time)

    def restore(self, checkpoint: object) -> None:
        """Set the clock back (or forward) to a :meth:`checkpoint`'s time."""
        if not isinstance(checkpoint, LinearMooringCheckpoint):
            raise ValueError(f"not a checkpoint of a LinearMooringModel: {checkpoint!r}")
        self._time = checkpoint.time
