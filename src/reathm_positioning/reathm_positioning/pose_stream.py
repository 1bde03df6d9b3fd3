"""The stream of QTM frames -> stamped platform poses, the pose estimates the numerical
substructure receives (thesis 2.2.3, Fig. 2.9), with every count a diagnostic reports.

One :class:`PoseStream` per client, fed from the client's I/O thread and read (counts, the
clock offset) from any other: frames received, frames dropped (gaps in QTM's frame numbers: QTM
numbers every camera frame, and ``streamframes allframes`` asks for each), lost bodies,
residuals over the threshold, malformed packets, reconnects, and stamps withheld so that the
poses' stamps only ever go forward (clock_offset). It does no I/O.
"""
from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass

from reathm_positioning.clock_offset import ClockOffsetEstimator
from reathm_positioning.platform_frame import PlatformFrame, PlatformPose, Rejection, SixDofSample

__all__ = ["StreamCounts", "PoseStream"]

MICROSECOND = 1e-6
#: The count each kind of Rejection adds to.
COUNTED_AS = {"lost_body": "lost_body", "residual": "residual", "malformed": "malformed",
              "withheld": "stamps_withheld"}


@dataclass(frozen=True)
class StreamCounts:
    """Everything counted since the client started (all connections)."""

    frames: int = 0            # 6D frames received
    poses: int = 0             # poses given out
    dropped: int = 0           # frames QTM numbered but never sent (gaps in frame numbers)
    lost_body: int = 0         # frames in which QTM had lost the body (NaN)
    residual: int = 0          # frames whose residual was over the threshold
    malformed: int = 0         # packets or frames that could not be read, skipped
    reconnects: int = 0        # connections after the first
    stamps_withheld: int = 0   # poses held back: their stamp would not be after the last one
    frame_number_resets: int = 0   # QTM's frame number went back (a new measurement)


class PoseStream:
    """Frames in, stamped platform poses out (module docstring).

    ``process(sample, receipt_time)`` returns the :class:`PlatformPose` of a frame, stamped
    with its acquisition time on the receipt clock (frame time + the estimated offset - the
    ``latency`` the offset cannot see: reathm_positioning.config, ``qtm.latency``), or
    the :class:`Rejection` saying why the frame gives none (``lost_body``, ``residual``,
    ``malformed``, or ``withheld``: its stamp would not be after the last pose's)."""

    def __init__(self, frame: PlatformFrame, offset_window: float, latency: float = 0.0):
        if not 0.0 <= latency < 1.0:
            raise ValueError(f"latency must be in [0, 1) s, got {latency}")
        self._frame = frame
        self._latency = latency
        self._offset = ClockOffsetEstimator(offset_window)
        self._lock = threading.Lock()
        self._counts = StreamCounts()
        self._last_frame_number: int | None = None
        self._last_stamp: float | None = None
        self._current_offset: float | None = None
        self.last_problem: Rejection | None = None

    @property
    def counts(self) -> StreamCounts:
        with self._lock:
            return self._counts

    @property
    def offset(self) -> float | None:
        """The current clock offset estimate (receipt clock minus QTM's, s), None before a
        connection's first frame."""
        with self._lock:
            return self._current_offset

    def _add(self, **increments: int) -> None:
        with self._lock:
            self._counts = dataclasses.replace(self._counts, **{
                name: getattr(self._counts, name) + value for name, value in increments.items()})

    def _problem(self, rejection: Rejection) -> None:
        self._add(**{COUNTED_AS[rejection.kind]: 1})
        self.last_problem = rejection

    def begin_connection(self, reconnect: bool) -> None:
        """A new connection: frame numbers and QTM's clock are taken afresh (frames QTM made
        while disconnected are not counted as dropped; QTM may have restarted meanwhile)."""
        self._last_frame_number = None
        self._offset.reset()
        with self._lock:
            self._current_offset = None
        if reconnect:
            self._add(reconnects=1)

    def count_malformed(self, detail: str) -> None:
        """A packet or frame that could not be read (counted, skipped)."""
        self._problem(Rejection("malformed", detail))

    def process(self, sample: SixDofSample, receipt_time: float) -> PlatformPose | Rejection:
        """The stamped pose of a frame, or why it gives none (counted, kept as
        ``last_problem``)."""
        self._add(frames=1)
        self._count_gap(sample.frame_number)
        frame_time = sample.timestamp_us * MICROSECOND
        offset = self._offset.update(frame_time, receipt_time)
        with self._lock:
            self._current_offset = offset
        result = self._frame.pose(sample)
        if isinstance(result, Rejection):
            self._problem(result)
            return result
        stamp = frame_time + offset - self._latency
        if self._last_stamp is not None and stamp <= self._last_stamp:
            withheld = Rejection("withheld", f"stamp {stamp:.6f} s not after the last "
                                             f"{self._last_stamp:.6f} s (the offset fell)")
            self._problem(withheld)
            return withheld
        self._last_stamp = stamp
        self._add(poses=1)
        position, quaternion = result
        return PlatformPose(sample.frame_number, stamp, position, quaternion)

    def _count_gap(self, frame_number: int) -> None:
        last, self._last_frame_number = self._last_frame_number, frame_number
        if last is None:
            return
        if frame_number > last:
            if frame_number - last > 1:
                self._add(dropped=frame_number - last - 1)
        else:
            self._add(frame_number_resets=1)
