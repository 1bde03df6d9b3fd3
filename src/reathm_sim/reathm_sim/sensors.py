"""Sensor models of the simulated basin: load cells (eq. 2.8), motion capture, encoders.

- :class:`LoadCell`: f_m = (1 + alpha) f + beta + eps (thesis eq. 2.8), eps ~ N(0, sigma^2),
  with an optional linear bias drift (temperature, thesis 2.2.3 "Force Estimation") and a
  tare offset removed from the reading, as in the re-synchronisation at the pretensioned
  equilibrium of C-2 section 3.3.
- :class:`MotionCapture`: samples the true pose at its own rate on the grid t_k = k / rate,
  adds Gaussian noise, and delivers each sample ``delay`` seconds after its acquisition time
  t_k; the sample keeps t_k (it becomes the header stamp on the wire).
- :class:`Encoder`: optional quantisation of an angle to whole counts per revolution.

All randomness comes from a numpy ``Generator`` passed in, so runs are reproducible.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["LoadCellParameters", "LoadCell", "MotionCaptureParameters", "PoseSample",
           "MotionCapture", "Encoder"]


def _check(name: str, value: float, minimum: float | None = None, strict: bool = False) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if minimum is not None and (value <= minimum if strict else value < minimum):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum}, got {value}")
    return value


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


# ---------------------------------------------------------------------- load cell
@dataclass(frozen=True)
class LoadCellParameters:
    """eq. 2.8 coefficients.

    Attributes:
        scale_error: alpha (dimensionless, > -1).
        bias: beta at t = 0, N.
        noise: standard deviation of eps, N (>= 0).
        bias_rate: d beta / dt, N/s (slow drift).
    """

    scale_error: float = 0.0
    bias: float = 0.0
    noise: float = 0.0
    bias_rate: float = 0.0

    def __post_init__(self) -> None:
        if _check("scale_error", self.scale_error) <= -1.0:
            raise ValueError(f"scale_error must be > -1, got {self.scale_error}")
        _check("bias", self.bias)
        _check("noise", self.noise, 0.0)
        _check("bias_rate", self.bias_rate)


class LoadCell:
    """A strain-gauge load cell at the end effector, eq. 2.8, with a tare offset.

    reading = (1 + alpha) f + beta(t) + eps - tare_offset.
    """

    def __init__(self, parameters: LoadCellParameters, rng: np.random.Generator):
        self.parameters = parameters
        self._rng = rng
        self._bias = float(parameters.bias)
        self._bias_time = 0.0
        self._tare_offset = 0.0

    def bias(self, time: float = 0.0) -> float:
        """beta(t), N."""
        return self._bias + self.parameters.bias_rate * (time - self._bias_time)

    def set_bias(self, bias: float, time: float = 0.0) -> None:
        """Set beta to ``bias`` at ``time`` (it drifts from there at bias_rate)."""
        self._bias = _check("bias", bias)
        self._bias_time = _check("time", time)

    @property
    def tare_offset(self) -> float:
        """The estimated bias currently subtracted from every reading, N."""
        return self._tare_offset

    def raw(self, force: float, time: float = 0.0) -> float:
        """f_m of eq. 2.8 without the tare offset, N."""
        force = _check("force", force)
        noise = (self.parameters.noise * self._rng.standard_normal()
                 if self.parameters.noise else 0.0)
        return (1.0 + self.parameters.scale_error) * force + self.bias(time) + noise

    def measure(self, force: float, time: float = 0.0) -> float:
        """The reading for true force ``force`` (N) at ``time`` (s): eq. 2.8 minus the tare."""
        return self.raw(force, time) - self._tare_offset

    def tare(self, force: float, reference_force: float | None = None, time: float = 0.0,
             samples: int = 100) -> float:
        """Re-zero against a known load: average ``samples`` raw readings of the true ``force``
        and store the offset that makes the reading equal ``reference_force`` (default: the
        true force, i.e. an ideal reference). Returns the new offset, N.

        The scale error alpha is not corrected: after taring at force f_t the error at force f
        is alpha (f - f_t) + (bias drift since the tare) + noise.
        """
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ValueError(f"samples must be an integer >= 1, got {samples!r}")
        reference = _check("force", force) if reference_force is None else _check(
            "reference_force", reference_force)
        mean = float(np.mean([self.raw(force, time) for _ in range(samples)]))
        self._tare_offset = mean - reference
        return self._tare_offset


# ---------------------------------------------------------------------- motion capture
@dataclass(frozen=True)
class MotionCaptureParameters:
    """Attributes:
        rate: sampling rate, Hz (> 0); samples are acquired at t_k = k / rate.
        delay: time from acquisition to delivery, s (>= 0).
        position_noise: standard deviation of x, y, z noise, m (>= 0).
        angle_noise: standard deviation of roll, pitch, yaw noise, rad (>= 0).
    """

    rate: float = 200.0
    delay: float = 0.01
    position_noise: float = 0.0
    angle_noise: float = 0.0

    def __post_init__(self) -> None:
        _check("rate", self.rate, 0.0, strict=True)
        _check("delay", self.delay, 0.0)
        _check("position_noise", self.position_noise, 0.0)
        _check("angle_noise", self.angle_noise, 0.0)


class PoseSample(NamedTuple):
    """One motion-capture sample: the pose acquired at ``acquisition_time`` (s).

    A named tuple, so ``for stamp, pose in sim.pop_pose_samples()`` works too.
    """

    acquisition_time: float
    pose: np.ndarray        # (x, y, z, roll, pitch, yaw), m and rad, yaw in [-pi, pi)


class MotionCapture:
    """Camera-based pose tracking: fixed-rate sampling, Gaussian noise, transport delay.

    Feed it the true pose trajectory step by step with :meth:`sample_interval`; collect the
    samples whose delivery time has come with :meth:`pop_delivered`.
    """

    _TOLERANCE = 1e-9

    def __init__(self, parameters: MotionCaptureParameters, rng: np.random.Generator,
                 start_time: float = 0.0):
        self.parameters = parameters
        self._rng = rng
        self._period = 1.0 / parameters.rate
        self._next_index = max(0, math.ceil(start_time * parameters.rate - self._TOLERANCE))
        self._pending: deque[PoseSample] = deque()
        sigma = np.array([parameters.position_noise] * 3 + [parameters.angle_noise] * 3)
        self._sigma = sigma
        self._noisy = bool(np.any(sigma > 0.0))

    @property
    def next_acquisition_time(self) -> float:
        return self._next_index * self._period

    def due_by(self, time: float) -> bool:
        """True if a sample is to be acquired at or before ``time`` (s)."""
        return self._next_index * self._period <= time + self._TOLERANCE

    def acquire(self, time: float, pose: np.ndarray) -> PoseSample:
        """Record the true ``pose`` at ``time`` as a (noisy) sample and queue it."""
        measured = np.array(pose, dtype=float)
        if self._noisy:
            measured = measured + self._sigma * self._rng.standard_normal(6)
        measured[3:] = _wrap(measured[3:])
        sample = PoseSample(float(time), measured)
        self._pending.append(sample)
        return sample

    def sample_interval(self, start_time: float, start_pose: np.ndarray, end_time: float,
                        end_pose: np.ndarray) -> int:
        """Acquire every grid time t_k in (start_time, end_time] (and t_k = start_time if it
        has not been acquired yet), the pose linearly interpolated between the two ends
        (angles along the shorter arc). Returns the number of samples acquired."""
        count = 0
        if not self.due_by(end_time):
            return count
        span = end_time - start_time
        difference = np.array(end_pose, dtype=float) - np.asarray(start_pose, dtype=float)
        difference[3:] = _wrap(difference[3:])
        while True:
            acquisition_time = self._next_index * self._period
            if acquisition_time > end_time + self._TOLERANCE:
                break
            fraction = 1.0 if span <= 0.0 else min(max((acquisition_time - start_time) / span,
                                                       0.0), 1.0)
            self.acquire(acquisition_time, np.asarray(start_pose, dtype=float)
                         + fraction * difference)
            self._next_index += 1
            count += 1
        return count

    def pop_delivered(self, now: float) -> list[PoseSample]:
        """Samples with acquisition_time + delay <= now, oldest first, removed from the queue."""
        delivered = []
        deadline = now - self.parameters.delay + self._TOLERANCE
        while self._pending and self._pending[0].acquisition_time <= deadline:
            delivered.append(self._pending.popleft())
        return delivered

    @property
    def pending_count(self) -> int:
        """Samples acquired but not yet delivered."""
        return len(self._pending)


# ---------------------------------------------------------------------- encoders
@dataclass(frozen=True)
class Encoder:
    """Angle encoder with ``counts_per_revolution`` counts (0 = ideal, no quantisation)."""

    counts_per_revolution: int = 0

    def __post_init__(self) -> None:
        counts = self.counts_per_revolution
        if isinstance(counts, bool) or not isinstance(counts, int) or counts < 0:
            raise ValueError(f"counts_per_revolution must be an integer >= 0, got {counts!r}")

    @property
    def resolution(self) -> float:
        """One count, rad (0 for an ideal encoder)."""
        if self.counts_per_revolution == 0:
            return 0.0
        return 2.0 * math.pi / self.counts_per_revolution

    def read(self, angle: float) -> float:
        """The angle rounded to a whole number of counts, rad."""
        if self.counts_per_revolution == 0:
            return float(angle)
        step = self.resolution
        return round(float(angle) / step) * step
