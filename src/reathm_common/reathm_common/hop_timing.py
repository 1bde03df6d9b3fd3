"""Where one hop of the loop spends its time, message by message (issue 14: measured, not
guessed).

A loop node handles each input in three steps: the message waits (DDS transport, the
executor's wake-up, other callbacks ahead of it), the core computes, the output is encoded and
published. :class:`HopTiming` takes three clock readings per message: the input's age at the
callback's start (now minus its header stamp, the pose acquisition time: stamps are carried
through the chain, DESIGN.md), the core's duration and the publish's duration. ``summary()``
gives medians and 99th percentiles in ms over the last ``capacity`` messages; the nodes report
them on /diagnostics and ``bench/loop.py`` prints them per hop beside the bag's ages.

The clock is the system clock (``time.time``), which is ROS time here (no simulated time):
ages compare across the processes of one computer.
"""
from __future__ import annotations

import time

import numpy as np

__all__ = ["HopTiming"]


class HopTiming:
    def __init__(self, capacity: int = 4000):
        if capacity < 1:
            raise ValueError("capacity must be at least 1")
        self._samples = np.zeros((capacity, 3))   # age at start, core, publish (s)
        self._count = 0
        self._started = 0.0
        self._age = 0.0
        self._core_done = 0.0

    def begin(self, stamp_seconds: float) -> None:
        """The callback starts on an input stamped ``stamp_seconds``."""
        self._started = time.time()
        self._age = self._started - stamp_seconds

    def core_done(self) -> None:
        self._core_done = time.time()

    def published(self) -> None:
        """The output is out: the message's three figures are recorded."""
        now = time.time()
        row = self._samples[self._count % self._samples.shape[0]]
        row[0] = self._age
        row[1] = self._core_done - self._started
        row[2] = now - self._core_done
        self._count += 1

    @property
    def count(self) -> int:
        return self._count

    def summary(self) -> dict[str, float]:
        """``age_at_start``, ``core`` and ``publish``: ``<name>_median_ms`` and
        ``<name>_p99_ms``; ``samples``. Empty before the first message."""
        held = min(self._count, self._samples.shape[0])
        if not held:
            return {}
        values = self._samples[:held] * 1e3
        medians = np.median(values, axis=0)
        tails = np.percentile(values, 99, axis=0)
        result: dict[str, float] = {"samples": float(self._count)}
        for column, name in enumerate(("age_at_start", "core", "publish")):
            result[f"{name}_median_ms"] = round(float(medians[column]), 4)
            result[f"{name}_p99_ms"] = round(float(tails[column]), 4)
        return result
