"""The numerical substructure seam: the protocol every numerical model implements, and the
core that drives a model from the pose stream (thesis section 2.2.3, Fig. 2.6).

A numerical substructure model turns the motion of the physical substructure (the platform
pose eta and its rate) into the interface load w_I that the cables must apply. It may have
state of its own (a lumped-mass mooring such as MoorDyn has line positions and velocities),
so the protocol is a time-stepped one:

    model.start(time, pose, velocity)           # once, at the first pose (initial conditions)
    wrench = model.step(time, pose, velocity)   # at every pose sample after that
    saved = model.checkpoint()                  # an opaque snapshot of the model's state
    model.restore(saved)                        # back to that snapshot (and to its time)

Conventions (the same for every model):

* ``pose`` eta = (x, y, z, roll, pitch, yaw) of {b} in {a} (m, rad), shape (6,);
* ``velocity`` = d(eta)/dt, the time derivative of those six coordinates (m/s, rad/s: the
  linear velocity in {a} and the Euler-angle rates), shape (6,);
* the returned wrench [Fx, Fy, Fz, Mx, My, Mz] has its forces in {a} (N) and its moments
  about O^b (N m), the convention of w = W(eta) f (eq. 2.4); model scale, like every other
  quantity in the loop (Froude scaling of inputs and outputs is not done here);
* ``time`` is in seconds on the caller's clock (the acquisition time of the pose sample).

Time-step contract:

* the caller steps the model at the pose rate (200 Hz in the barge tests), with times that
  never decrease after :meth:`SubstructureModel.start`; a model sub-steps internally when
  its own stable step is shorter than the interval between two calls (MoorDyn does), and a
  longer interval (a lost sample, a gap) is one longer step;
* ``step`` at the time of the previous call (or of ``start``) returns the load at that
  instant for the given motion without advancing the model: this is how a caller gets the
  load at the start state;
* a time earlier than the previous call is refused with ValueError (only :meth:`restore`
  goes back); so are non-finite or mis-shaped inputs; ``step`` before ``start`` raises
  RuntimeError;
* ``checkpoint`` / ``restore`` let a caller try a step and take it back (the ideal twin of
  :class:`reathm_sim.basin.BasinSimulation` evaluates each Runge-Kutta stage this way); a
  stateless model implements them trivially (its clock is its only state).

One model instance serves one motion: the hybrid loop and the ideal twin each build their
own instance from the same factory
(:func:`reathm_numerical.config.substructure_factory_from_params`).

:class:`SubstructureStepper` is the core of the ``numerical_substructure`` node and of the
in-process loop: it starts the model at the first pose and estimates the velocity that the
pose topic does not carry (motion capture gives pose only) from the last poses
(:class:`PoseRateEstimator`: the slope of the least-squares line through them), over
intervals up to a velocity gap that follows the configured pose period
(:func:`reathm_numerical.config.velocity_gap_from_params`).

A stepper's checkpoint (:meth:`SubstructureStepper.checkpoint`, a
:class:`SubstructureStepperCheckpoint`) is the model's checkpoint together with the stepper's
own state (the last stamp, the velocity estimator's window of poses and stamps, the gap
counter), plain data that pickles: restored into a stepper of the same configuration, also a
fresh one in a restarted process, the poses after it give the loads of the uninterrupted run.
The ``numerical_substructure`` node saves one every ``numerical.checkpoint.interval`` of pose
time (:mod:`reathm_numerical.checkpoint_file`), so a restarted node resumes the mooring's
state.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from reathm_numerical.mooring import validate_pose, validate_six, wrap_angle

__all__ = ["SubstructureModel", "SubstructureFactory", "SubstructureStepper", "PoseRateEstimator",
           "SubstructureStepperCheckpoint", "PoseRateCheckpoint", "validate_velocity",
           "validate_time", "check_wrench", "VELOCITY_GAP_SAMPLES", "MAX_RATE_WINDOW"]

#: The longest interval between consecutive poses still differenced into a velocity, in pose
#: periods: one or two lost samples do not reset the estimate (25 ms at the 200 Hz of the
#: barge tests). The period is configuration (:func:`reathm_numerical.config.
#: velocity_gap_from_params`), so is the gap.
VELOCITY_GAP_SAMPLES = 5
#: The most poses the velocity estimate may fit (a 0.5 s window at 200 Hz).
MAX_RATE_WINDOW = 100

_FULL_TURN = 2.0 * math.pi


@runtime_checkable
class SubstructureModel(Protocol):
    """A numerical substructure model (module docstring: conventions and time-step contract)."""

    def start(self, time: float, pose: Sequence[float] | np.ndarray,
              velocity: Sequence[float] | np.ndarray) -> None:
        """Set the initial conditions at ``time``: the platform at ``pose`` moving with
        ``velocity`` (d eta / dt). Calling it again restarts the model."""

    def step(self, time: float, pose: Sequence[float] | np.ndarray,
             velocity: Sequence[float] | np.ndarray) -> np.ndarray:
        """Advance to ``time`` with the platform at ``pose`` and ``velocity``; return w_I at
        ``time``, shape (6,) (forces in {a}, moments about O^b)."""

    def checkpoint(self) -> object:
        """An opaque snapshot of the model's state, time included (bytes or any object)."""

    def restore(self, checkpoint: object) -> None:
        """Return to a snapshot taken by :meth:`checkpoint` of this model."""


#: Builds a fresh, not yet started model instance.
SubstructureFactory = Callable[[], SubstructureModel]


def validate_time(time: float) -> float:
    """``time`` as a float, or ValueError if it is not finite."""
    value = float(time)
    if not math.isfinite(value):
        raise ValueError(f"time must be finite, got {time}")
    return value


def validate_velocity(velocity: Sequence[float] | np.ndarray) -> np.ndarray:
    """``velocity`` (d eta / dt) as a float array of shape (6,), or ValueError."""
    return validate_six(velocity, "velocity", "d(x, y, z, roll, pitch, yaw)/dt")


def check_wrench(wrench: object, source: str) -> np.ndarray:
    """A model's output as a finite float array of shape (6,), or ValueError naming ``source``."""
    array = np.asarray(wrench, dtype=float)
    if array.shape != (6,) or not all(map(math.isfinite, array.tolist())):
        raise ValueError(f"{source} must return a finite 6-vector wrench, got {wrench!r}")
    return array


@dataclass(frozen=True)
class PoseRateCheckpoint:
    """A :class:`PoseRateEstimator`'s state: its ring of ``window`` slots as they are (stamps
    and poses, plain floats; slots not yet filled hold what they held), how many are filled
    and the slot the next pose goes to. Kept slot for slot, so that a restored estimator sums
    in the same order and fits bit for bit the same line."""

    window: int
    times: tuple[float, ...]
    poses: tuple[tuple[float, ...], ...]
    count: int
    next_slot: int


def _check_checkpoint_type(checkpoint: object, kind: type, owner: str) -> None:
    """ValueError unless ``checkpoint`` is a ``kind`` (the checkpoint of an ``owner``)."""
    if not isinstance(checkpoint, kind):
        raise ValueError(f"not a checkpoint of a {owner}: {type(checkpoint).__name__}")


class PoseRateEstimator:
    """The pose and d eta / dt at each new pose from the last ``window`` poses: the
    least-squares line through them, per coordinate (angles relative to the newest, wrapped),
    on the poses' own stamps,

        rate = sum_i (t_i - t_mean) (eta_i - eta_mean) / sum_i (t_i - t_mean)^2,
        pose = eta_mean + rate (t_newest - t_mean)      (the line at the newest stamp).

    A window of 2 is the newest pose itself and the backward difference of consecutive
    poses. The line's slope is the rate at the window's mean time: (window - 1) / 2 pose
    periods late for a smooth motion (2.5 ms at 200 Hz for the backward difference, 25 ms
    for a window of 11), with the position noise sigma divided by T sqrt(N (N^2 - 1) / 12)
    instead of T / sqrt(2): 15 times less at N = 11; the line's end is not late for a
    motion at constant rate and carries 0.56 sigma at N = 11. Motion capture gives pose
    only; a model whose load grows with the velocity (a mooring line's drag, quadratic in
    it) turns noise on the fairleads' motion into load, and a mean of |v| v over noise into
    damping. Until ``window`` poses have come (after :meth:`reset` too) the fit takes those
    there are; one pose gives itself and zero rate.
    """

    def __init__(self, window: int = 2):
        if isinstance(window, bool) or not isinstance(window, int) \
                or not 2 <= window <= MAX_RATE_WINDOW:
            raise ValueError(f"window must be an integer in [2, {MAX_RATE_WINDOW}], "
                             f"got {window!r}")
        self.window = window
        self._times = np.zeros(window)
        self._poses = np.zeros((window, 6))
        self._count = 0
        self._next = 0

    def reset(self) -> None:
        """Forget the poses (a gap): the next one starts a new fit."""
        self._count = 0
        self._next = 0

    def checkpoint(self) -> PoseRateCheckpoint:
        """The window of poses and stamps as plain data (:class:`PoseRateCheckpoint`)."""
        return PoseRateCheckpoint(self.window, tuple(self._times.tolist()),
                                  tuple(tuple(row) for row in self._poses.tolist()),
                                  self._count, self._next)

    def restore(self, checkpoint: PoseRateCheckpoint) -> None:
        """Back to a :meth:`checkpoint` of an estimator of the same window (ValueError for
        another window or a malformed checkpoint; then nothing changes)."""
        _check_checkpoint_type(checkpoint, PoseRateCheckpoint, "PoseRateEstimator")
        if checkpoint.window != self.window:
            raise ValueError(f"the checkpoint's velocity estimate fits {checkpoint.window} "
                             f"poses, this one {self.window} (numerical.pose_rate_window)")
        times = np.array(checkpoint.times, dtype=float)
        poses = np.array(checkpoint.poses, dtype=float)
        if times.shape != (self.window,) or poses.shape != (self.window, 6) \
                or not 0 <= checkpoint.count <= self.window \
                or not 0 <= checkpoint.next_slot < self.window:
            raise ValueError(f"malformed PoseRateEstimator checkpoint: stamps {times.shape}, "
                             f"poses {poses.shape}, count {checkpoint.count!r}, next slot "
                             f"{checkpoint.next_slot!r} for a window of {self.window}")
        self._times, self._poses = times, poses
        self._count, self._next = checkpoint.count, checkpoint.next_slot

    def push(self, time: float, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pose, rate) at the newest stamp after adding ``pose`` (shape (6,)) at ``time``."""
        self._times[self._next] = time
        self._poses[self._next] = pose
        self._next = (self._next + 1) % self.window
        self._count = min(self._count + 1, self.window)
        if self._count < 2:
            return pose.copy(), np.zeros(6)
        if self._count < self.window:
            times, poses = self._times[:self._count], self._poses[:self._count]
        else:
            times, poses = self._times, self._poses
        relative = poses - pose
        # The angles wrapped to [-pi, pi) as wrap_angle does (numpy's remainder is fmod, then
        # + 2 pi below 0), and the means as numpy's mean (a sum over the count), on whole
        # arrays: per element in Python they cost 2/3 of the numerical node's pose.
        angles = relative[:, 3:]
        np.remainder(angles + math.pi, _FULL_TURN, out=angles)
        angles -= math.pi
        count = times.shape[0]
        mean_time = times.sum() / count
        offsets = times - mean_time
        mean = relative.sum(axis=0) / count
        rate = offsets.dot(relative - mean) / offsets.dot(offsets)
        fitted = pose + mean + rate * (time - mean_time)
        if self._count == 2:
            fitted = pose.copy()          # the line through two poses ends at the newest
        for index in (3, 4, 5):
            fitted[index] = wrap_angle(float(fitted[index]))
        return fitted, rate


@dataclass(frozen=True)
class SubstructureStepperCheckpoint:
    """A :class:`SubstructureStepper`'s state, plain picklable data.

    Attributes:
        model: the model's own checkpoint (:meth:`SubstructureModel.checkpoint`: for MoorDyn
            its ``Serialize`` bytes and its clock, :class:`reathm_numerical.moordyn_mooring.
            MoorDynCheckpoint`; for the linear model its clock).
        last_time: the stamp of the last pose taken, s (None before the first).
        velocity: d eta / dt given to the model at that pose.
        gap_resets: the gaps counted so far.
        rate: the velocity estimator's window (:class:`PoseRateCheckpoint`).
        velocity_gap: s, the stepper's gap (configuration, checked on restore).
    """

    model: object
    last_time: float | None
    velocity: tuple[float, ...]
    gap_resets: int
    rate: PoseRateCheckpoint
    velocity_gap: float


class SubstructureStepper:
    """Drives a :class:`SubstructureModel` from a stream of stamped poses (the pose topic).

    The first pose starts the model at rest; every pose after it steps the model with the
    pose and velocity estimated from the last ``rate_window`` poses
    (:class:`PoseRateEstimator`; 2: the pose itself and the backward difference of
    consecutive poses, (eta_k - eta_{k-1}) / (t_k - t_{k-1}), half a sample late and
    carrying the motion-capture noise divided by the interval). After a gap longer than
    ``velocity_gap`` the estimate restarts: that pose gets zero velocity (one pose gives no
    rate) and the model is stepped over the gap as one long step. A pose whose stamp is not
    later than the previous one is refused with ValueError (the model cannot go back), and
    so is a non-finite pose; a refused pose changes nothing.

    Args:
        model: a fresh model (not started); the stepper owns it from now on.
        velocity_gap: s, > 0: :data:`VELOCITY_GAP_SAMPLES` pose periods of the configured
            pose rate (:func:`reathm_numerical.config.velocity_gap_from_params`), no fixed
            default: a gap shorter than one pose period would zero every velocity.
        rate_window: poses the velocity estimate fits (``numerical.pose_rate_window``).

    :meth:`checkpoint` and :meth:`restore` save and restore the model's state and the
    stepper's own (module docstring); a restored stepper refuses poses stamped at or before
    the checkpoint's last pose, as it refuses any old stamp.
    """

    def __init__(self, model: SubstructureModel, velocity_gap: float, rate_window: int = 2):
        if not isinstance(model, SubstructureModel):
            raise TypeError(f"model must implement SubstructureModel, got {type(model).__name__}")
        velocity_gap = float(velocity_gap)
        if not math.isfinite(velocity_gap) or velocity_gap <= 0.0:
            raise ValueError(f"velocity_gap must be finite and > 0 s, got {velocity_gap}")
        self.model = model
        self.velocity_gap = velocity_gap
        self._rate = PoseRateEstimator(rate_window)
        self._last_time: float | None = None
        self.gap_resets = 0
        self.velocity = np.zeros(6)

    @property
    def started(self) -> bool:
        """True once the first pose has started the model."""
        return self._last_time is not None

    @property
    def last_time(self) -> float | None:
        """The stamp of the last pose taken, s (None before the first)."""
        return self._last_time

    def checkpoint(self) -> SubstructureStepperCheckpoint:
        """The model's checkpoint and the stepper's state
        (:class:`SubstructureStepperCheckpoint`); raises what the model's own checkpoint raises
        (SubstructureModelFailure for a failed model)."""
        return SubstructureStepperCheckpoint(
            model=self.model.checkpoint(), last_time=self._last_time,
            velocity=tuple(float(value) for value in self.velocity),
            gap_resets=self.gap_resets, rate=self._rate.checkpoint(),
            velocity_gap=self.velocity_gap)

    def restore(self, saved: SubstructureStepperCheckpoint) -> None:
        """Back (or on, in a fresh stepper of the same configuration) to a :meth:`checkpoint`.
        ValueError for a checkpoint of a stepper with another velocity gap or rate window, or
        one the model refuses (another model or configuration); then nothing changes."""
        _check_checkpoint_type(saved, SubstructureStepperCheckpoint, "SubstructureStepper")
        if saved.velocity_gap != self.velocity_gap:
            raise ValueError(f"the checkpoint's velocity gap is {saved.velocity_gap!r} s, this "
                             f"stepper's {self.velocity_gap!r} s (load_reference.sample_period)")
        velocity = np.array(saved.velocity, dtype=float)
        if velocity.shape != (6,) or (saved.last_time is not None
                                      and not math.isfinite(saved.last_time)):
            raise ValueError(f"malformed SubstructureStepper checkpoint: last_time "
                             f"{saved.last_time!r}, velocity {saved.velocity!r}")
        rate = PoseRateEstimator(self._rate.window)
        rate.restore(saved.rate)                  # checked before anything changes
        self.model.restore(saved.model)
        self._rate = rate
        self._last_time = saved.last_time
        self.velocity = velocity
        self.gap_resets = int(saved.gap_resets)

    def push(self, time: float, pose: Sequence[float] | np.ndarray) -> np.ndarray:
        """w_I for the pose sample acquired at ``time`` (s), shape (6,)."""
        time = validate_time(time)
        eta = validate_pose(pose).copy()   # kept: the caller may reuse its buffer
        if self._last_time is None:
            eta, velocity = self._rate.push(time, eta)       # one pose: itself, zero rate
            self.model.start(time, eta, velocity)
            gap = False
        else:
            interval = time - self._last_time
            if interval <= 0.0:
                raise ValueError(f"pose stamp {time:.6f} s is not later than the previous "
                                 f"pose's {self._last_time:.6f} s")
            gap = interval > self.velocity_gap
            if gap:
                self._rate.reset()
            eta, velocity = self._rate.push(time, eta)
        wrench = check_wrench(self.model.step(time, eta, velocity), type(self.model).__name__)
        self._last_time, self.velocity = time, velocity
        self.gap_resets += int(gap)
        return wrench
