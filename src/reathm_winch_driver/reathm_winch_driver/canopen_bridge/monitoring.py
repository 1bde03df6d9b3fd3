"""What the canopen_bridge node publishes about each winch, computed without ROS.

* :class:`StampMapper`: a CAN acquisition stamp (python-can timestamp of the TPDO) on the
  node's clock. SocketCAN and python-can's virtual bus stamp frames with the wall clock
  (seconds since the epoch), which is the ROS clock of a node without sim time: such stamps
  are kept, corrected by the current ROS - wall clock offset. An interface whose stamps count
  from elsewhere (e.g. the adapter's uptime) gets a learnt offset: the smallest receive-time
  minus stamp seen, since a frame cannot be received before it was stamped.
* :class:`DrumVelocityEstimator`: d theta_w / dt of the drum encoder (the drive reports no
  drum speed), the least-squares slope over the last few samples, restarted after a gap.
* :class:`WinchStateMonitor`: one winch's :class:`~.drive.WinchDriveState` turned into the
  fields of reathm_msgs/WinchState, once per new TPDO sample (and on a change of drive state
  or fault), with the sample age kept for /diagnostics.
"""
from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from .drive import WinchDriveState

__all__ = ["StampMapper", "DrumVelocityEstimator", "WinchStateSample", "WinchStateMonitor",
           "AgeStatistics"]


class StampMapper:
    """Map CAN acquisition stamps to the node's (ROS) clock, see the module docstring.

    ``epoch_tolerance``: a stamp within this many seconds of the wall clock counts as a wall
    clock stamp.
    """

    def __init__(self, epoch_tolerance: float = 60.0):
        if not (math.isfinite(epoch_tolerance) and epoch_tolerance > 0.0):
            raise ValueError(f"epoch_tolerance must be > 0 s, got {epoch_tolerance}")
        self._tolerance = epoch_tolerance
        self._learnt_offset = math.inf

    def to_clock(self, stamp: float, clock_now: float, wall_now: float) -> float:
        """``stamp`` (s, CAN clock) on the node's clock, given the node's and the wall clock's
        readings taken now. Non-finite stamps stay NaN."""
        if not math.isfinite(stamp):
            return math.nan
        if abs(stamp - wall_now) <= self._tolerance:
            return stamp + (clock_now - wall_now)
        self._learnt_offset = min(self._learnt_offset, clock_now - stamp)
        return stamp + self._learnt_offset


class DrumVelocityEstimator:
    """theta_w_dot from drum encoder samples: least-squares slope over the last ``window``
    samples (at least two), restarted when two samples are more than ``max_gap`` apart."""

    def __init__(self, window: int = 5, max_gap: float = 0.05):
        if window < 2:
            raise ValueError(f"window must be >= 2 samples, got {window}")
        if not (math.isfinite(max_gap) and max_gap > 0.0):
            raise ValueError(f"max_gap must be > 0 s, got {max_gap}")
        self._times: deque[float] = deque(maxlen=window)
        self._angles: deque[float] = deque(maxlen=window)
        self._max_gap = max_gap

    def update(self, time: float, drum_angle: float) -> float:
        """Add one sample (s, rad); the velocity estimate at it, rad/s (0 with one sample)."""
        if not (math.isfinite(time) and math.isfinite(drum_angle)):
            self._times.clear()
            self._angles.clear()
            return math.nan
        if self._times and (time <= self._times[-1] or time - self._times[-1] > self._max_gap):
            self._times.clear()
            self._angles.clear()
        self._times.append(time)
        self._angles.append(drum_angle)
        if len(self._times) < 2:
            return 0.0
        # The slope sum (t - t_mean)(theta - theta_mean) / sum (t - t_mean)^2 in plain floats:
        # five samples per winch per SYNC cost less than building numpy arrays for them.
        count = len(self._times)
        time_mean = math.fsum(self._times) / count
        angle_mean = math.fsum(self._angles) / count
        covariance = spread = 0.0
        for sample_time, angle in zip(self._times, self._angles):
            centred = sample_time - time_mean
            covariance += centred * (angle - angle_mean)
            spread += centred * centred
        return covariance / spread


@dataclass(frozen=True, slots=True)
class WinchStateSample:
    """The payload of one reathm_msgs/WinchState."""

    name: str
    stamp: float             # s, acquisition time (TPDO reception) on the node's clock
    shaft_angle: float       # rad, theta_s
    drum_angle: float        # rad, theta_w
    drum_velocity: float     # rad/s, estimated
    force: float             # N
    fault: bool              # a latched fault of this winch (or the drive in FAULT)
    drive_state: str         # CiA 402 state name, e.g. "OPERATION ENABLED"


class AgeStatistics:
    """Median and 99th percentile of the last ``size`` ages (s), reported in ms. Safe to add
    from one thread (the CAN cycle) while another reads the summary."""

    def __init__(self, size: int = 2000):
        self._ages: deque[float] = deque(maxlen=size)
        self._lock = threading.Lock()
        self.count = 0

    def add(self, age: float) -> None:
        if math.isfinite(age):
            with self._lock:
                self._ages.append(age)
                self.count += 1

    def summary_ms(self) -> dict[str, float]:
        with self._lock:
            if not self._ages:
                return {}
            ages = np.fromiter(self._ages, float) * 1e3
        return {"median_ms": float(np.median(ages)), "p99_ms": float(np.percentile(ages, 99))}


class WinchStateMonitor:
    """Turns the bridge's view of one winch into WinchState samples (module docstring)."""

    def __init__(self, name: str, velocity_window: int = 5, max_gap: float = 0.05,
                 stamps: StampMapper | None = None):
        self.name = name
        self._velocity = DrumVelocityEstimator(velocity_window, max_gap)
        self._stamps = stamps or StampMapper()
        self._last_clock_stamp = math.nan
        self._last_stamp = -math.inf
        self._last_condition: tuple[str, bool] | None = None
        self._last_velocity = 0.0
        self.ages = AgeStatistics()
        self.published = 0

    def update(self, state: WinchDriveState, clock_now: float, wall_now: float
               ) -> WinchStateSample | None:
        """The sample to publish for ``state``, or None when it holds nothing new (the same
        TPDO as last time, and the same drive state and fault). ``clock_now`` and ``wall_now``
        are the node's clock and the wall clock read now (s), see :class:`StampMapper`."""
        fault = state.faulted or state.cia402_state in ("FAULT", "FAULT REACTION ACTIVE")
        condition = (state.cia402_state, fault)
        new_sample = math.isfinite(state.stamp) and state.stamp > self._last_stamp
        if not new_sample and (condition == self._last_condition
                               or not math.isfinite(self._last_stamp)):
            return None   # nothing new, or nothing was ever sampled to stamp it with
        self._last_condition = condition
        if new_sample:
            self._last_stamp = state.stamp
            velocity = self._velocity.update(state.stamp, state.drum_angle)
            self._last_velocity = velocity if math.isfinite(velocity) else 0.0
            self._last_clock_stamp = self._stamps.to_clock(state.stamp, clock_now, wall_now)
            self.ages.add(clock_now - self._last_clock_stamp)
        # else: a change of drive state or fault without a new TPDO: the last sample's stamp.
        self.published += 1
        return WinchStateSample(
            name=self.name, stamp=self._last_clock_stamp, shaft_angle=state.shaft_angle,
            drum_angle=state.drum_angle, drum_velocity=self._last_velocity, force=state.force,
            fault=fault, drive_state=state.cia402_state)
