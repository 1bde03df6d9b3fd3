"""The bridge's safety policy, without threads or a bus: safe pretension, latching, following.

:class:`SafePretensionPolicy` decides, from what the bridge knows of its winches, whether the
commands are followed or every winch is held at safe pretension, and computes every target
the cycle sends. It reads the time only from its injected ``clock`` (``time.monotonic`` in
the bridge), reports through an injected ``report(level, winch, message)`` and raises a
latched fault of one winch through ``fault(winch, kind, message)``; so it is tested with a
fake clock and plain records (``test/test_canopen_policy.py``). It is not thread-safe: the
bridge calls it under its lock.

The rules (the module docstring of :mod:`.bridge` tells them from the bus side):

* safe pretension, J-3 eq. (7) with f_c the safe pretension, theta_c = theta_w + f_safe /
  k_theta_r + theta_0 at the last plausible drum angle, is held on every winch while a fault
  is latched (:meth:`latch`, until the bridge recovers: :meth:`clear_latch`, :meth:`resume`),
  while the input is bad (:meth:`input_fault`: a rejected command, or a winch whose command is
  older than ``can.command_timeout``; not latched: over once every winch has a fresh command
  newer than the bad one), and until every winch has a command after start or recovery;
* every target moves from the last target sent by at most one rate-limited step
  (``max_speed`` x ``sync_period``) towards a desired target clamped into the force window at
  the last plausible drum angle, reached at no more than ``max_speed`` (the static term of
  J-3 eq. (5) within [f_min, f_max]); towards safe pretension the spring deflection ramps at
  ``safe_ramp_speed`` and the target follows the drum
  (:meth:`SafePretensionPolicy._safe_pretension_target`); a drive not in
  OPERATION ENABLED is sent its plausible actual position (clamped into the window once the
  bridge had enabled it);
* a shaft or drum sample further from the last plausible one than ``max_speed`` allows over
  the SYNC periods between (at least one, at most ``can.feedback_timeout``'s) is refused and
  latched. A refused sample is no lost one: a reading refused by more than two periods'
  motion beyond its reach is remembered (the last few such readings of each signal), and a
  later sample that continues one of them (that moved from it no more than a drum could
  while a true one could not have reached it, or stays by it) is refused as well; so a
  reading that jumps and stays off, or walks on from there, earns no credit by staying, by
  SYNC count or by SYNCs sent late, while the true drum is followed after a glitch. The
  cost: a true drum whose reading continues a refused one (the reference lagging it after
  its encoder repeated a stale value) stays refused until stop() and start()
  (:meth:`SafePretensionPolicy.check_feedback`);
* a second sample of a signal within one SYNC interval that moved is dropped, and the
  reference's credit counts from one SYNC earlier (one of the two answered the SYNC before
  and came late, so the next sample may be a step further), never from before the
  reference it replaced; one within the resolution is taken but leaves the reference where
  the interval's first sample put it (see :meth:`SafePretensionPolicy.check_feedback`);
* a sample's SYNC interval is the one its CAN frame was received in, told by the frame's
  reception stamp against the send times of the SYNCs (:class:`SentSyncs`), so that answers
  the bridge processes late keep the intervals they arrived in; without a usable stamp, the
  interval the bridge processed it in (reported once when no frame has a usable stamp). A
  SYNC sent late credits the time it was late.
"""
from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

from . import cia402
from .config import BridgeConfig, WinchConfig
from .diagnostics import DiagnosticLevel
from .errors import CommandError

__all__ = ["SafePretensionPolicy", "SentSyncs", "WinchRecord", "INT32_MIN", "INT32_MAX",
           "is_feedback_fault"]

#: Range of the target position 0x607A (an INTEGER32).
INT32_MIN, INT32_MAX = -(2 ** 31), 2 ** 31 - 1

SHAFT, DRUM = "shaft angle", "drum angle"
#: The WinchRecord fields of each signal's reference: <prefix>, <prefix>_time, _sync, ...
_FIELD_PREFIX = {SHAFT: "shaft_reference", DRUM: "drum_reference"}
#: Samples labelled by their processing interval, none by its stamp, before that is reported
#: (an interface stamping frames in another clock; the first answers may come before the
#: first SYNC was recorded).
UNSTAMPED_WARN_AFTER = 32
#: Readings refused far off remembered per signal, the least recently seen dropped first
#: (check_feedback): a reading that alternates among more false values than this may be taken.
REFUSED_READINGS_KEPT = 4


def is_feedback_fault(kind: str) -> bool:
    """Whether a latched fault of this ``kind`` (the bridge's fault kinds) means the shaft or
    drum readings are not trusted: a refused sample (``implausible ...``, raised by
    :meth:`SafePretensionPolicy.check_feedback`) or a stale position or drum TPDO
    (``stale ...``, the bridge's supervision). A stale force alone is not."""
    return kind.startswith("implausible ") or (
        kind.startswith("stale ") and ("position" in kind or "drum angle" in kind))


def _credit_one_sync_back(drive: "WinchRecord", signal: str) -> None:
    """The reference of ``signal`` answered one SYNC earlier than its interval says (a later
    answer came in the same interval): its credit counts from one SYNC before, never from
    before the reference it replaced (check_feedback)."""
    prefix = _FIELD_PREFIX[signal]
    setattr(drive, f"{prefix}_origin", max(getattr(drive, f"{prefix}_floor"),
                                           getattr(drive, f"{prefix}_origin") - 1))


@dataclass(eq=False)    # compared by identity: two readings may have the same fields
class RefusedReading:
    """A reading of one signal refused far off (more than two periods' motion beyond its
    reach), carried on while later samples continue it
    (:meth:`SafePretensionPolicy.check_feedback`)."""

    value: float            # its latest sample, in the signal's unit (counts or rad)
    sync: int               # that sample's SYNC interval
    first_sync: int         # the interval it was first refused in
    excess: float           # how far beyond its reach it was refused, the most of its samples
    repeated: bool = False  # continued by a later sample: it stays, no one-off glitch


class SentSyncs:
    """The SYNCs the bridge sent, by number, with their send times on two clocks, to tell which
    SYNC a received TPDO answered and how long the drive had between two SYNCs.

    ``frame_clock`` must be the clock python-can stamps received frames with
    (``can.Message.timestamp``): CLOCK_REALTIME, i.e. ``time.time()``, on SocketCAN (the
    kernel's SO_TIMESTAMPNS reception stamp, ``can/interfaces/socketcan/socketcan.py``) and on
    the virtual bus (``time.time()`` when the frame was sent, ``can/interfaces/virtual.py``).
    Being a wall clock it can step (NTP), so the time between SYNCs is taken on the monotonic
    ``clock``, and a step of the frame clock against it (more than a tenth of a period between
    two SYNCs) makes the stamps of frames before it unusable (:meth:`answered`). A bus whose
    stamps come from another clock (an interface stamping in its own time base) gives stamps
    outside the recorded send times: they are not used either.

    Pure and not thread-safe (the bridge records and asks under its lock); the last ``kept``
    SYNCs are kept.
    """

    def __init__(self, period: float, kept: int, *, frame_clock: Callable[[], float] = time.time,
                 clock: Callable[[], float] = time.monotonic):
        self.period = period
        self.kept = max(2, int(kept))
        self.frame_clock = frame_clock
        self.clock = clock
        self.step_tolerance = period / 10.0   # s, frame clock against the monotonic clock
        self.clear()

    def clear(self) -> None:
        self._numbers: list[int] = []            # increasing SYNC numbers
        self._frame_times: list[float] = []      # their send times on the frame clock
        self._times: list[float] = []            # and on the monotonic clock
        self._offsets: list[float] = []          # frame clock - monotonic clock at each
        self._uncertainties: list[float] = []    # and how well that is known
        self._stamps_from = 0                    # first index whose frame time is comparable

    def record(self, number: int) -> None:
        """SYNC ``number`` (the bridge's count of SYNCs sent, this one included) is sent now:
        called right before it is transmitted, so that a frame received after it went out is
        never stamped before its send time."""
        before = self.clock()
        frame_time = self.frame_clock()
        now = self.clock()
        # The frame clock's offset from the monotonic one, to within half the time between the
        # two readings around it (the thread may be preempted there).
        offset, uncertainty = frame_time - 0.5 * (before + now), 0.5 * (now - before)
        if self._numbers and number <= self._numbers[-1]:
            self.clear()                         # another count: the old numbers mean nothing
        if self._numbers:
            drift = abs(offset - self._offsets[-1])
            if (drift > self.step_tolerance + uncertainty + self._uncertainties[-1]
                    or frame_time < self._frame_times[-1]):
                self._stamps_from = len(self._numbers)   # the frame clock stepped
        self._numbers.append(number)
        self._frame_times.append(frame_time)
        self._times.append(now)
        self._offsets.append(offset)
        self._uncertainties.append(uncertainty)
        if len(self._numbers) > 2 * self.kept:
            cut = len(self._numbers) - self.kept
            for kept in (self._numbers, self._frame_times, self._times, self._offsets,
                         self._uncertainties):
                del kept[:cut]
            self._stamps_from = max(0, self._stamps_from - cut)

    def answered(self, frame_time: float | None, processed_in: int) -> int | None:
        """The number of the latest SYNC sent before a frame stamped ``frame_time`` (frame
        clock) was received: the SYNC it answered, or a later one when it came late. Never
        above ``processed_in``, the interval the bridge processes it in (a stamp cannot make
        a frame younger than that). None when the stamp is not usable: missing (None, 0 or
        not finite), older than the SYNCs kept since the frame clock last stepped, or later
        than the frame clock's present (another clock)."""
        if frame_time is None or not math.isfinite(frame_time) or frame_time <= 0.0:
            return None
        first = self._stamps_from
        if first >= len(self._numbers) or frame_time < self._frame_times[first]:
            return None
        if frame_time > self.frame_clock() + self.step_tolerance:
            return None
        index = bisect.bisect_right(self._frame_times, frame_time, lo=first) - 1
        return min(self._numbers[index], processed_in)

    def periods_between(self, earlier: int, later: int) -> float | None:
        """Monotonic time from sending SYNC ``earlier`` to sending SYNC ``later``, in nominal
        SYNC periods; None when either is not kept."""
        if later <= earlier:
            return None
        first = bisect.bisect_left(self._numbers, earlier)
        last = bisect.bisect_left(self._numbers, later)
        if (first >= len(self._numbers) or self._numbers[first] != earlier
                or last >= len(self._numbers) or self._numbers[last] != later):
            return None
        return (self._times[last] - self._times[first]) / self.period


class WinchRecord(Protocol):
    """What the policy reads and writes of one winch (the bridge's :class:`.drive.WinchDrive`).

    The policy writes ``command_angle``, ``command_time``, ``holding_safe``,
    ``target_counts`` and ``target_drum_angle``, the plausible references and
    ``implausible``; the bridge's bring-up writes ``enabled`` and ``supervised``;
    ``cia402_state`` is the drive's last statusword."""

    name: str
    config: WinchConfig
    command_angle: float
    command_time: float | None      # clock time of the last accepted command
    enabled: bool                   # brought to OPERATION ENABLED by the bridge
    supervised: bool                # CiA 402 faults of this drive are watched
    holding_safe: bool
    target_counts: int | None       # last target sent (None: nothing may be sent yet)
    target_drum_angle: float        # the drum reference it was computed at, rad
    window_drum_angle: float        # the drum angle the last force window was taken at, rad
    window_lag_since: float         # clock time the drum reference got a step ahead of it
    shaft_reference: int | None     # last plausible shaft position, counts
    shaft_reference_time: float
    shaft_reference_sync: int       # SYNC interval it was received in
    shaft_reference_origin: int     # SYNC its motion credit counts from (see check_feedback)
    shaft_reference_floor: int      # the earliest SYNC it can have answered
    drum_reference: float           # last plausible drum angle, rad
    drum_reference_time: float
    drum_reference_sync: int
    drum_reference_origin: int
    drum_reference_floor: int
    implausible: dict[str, str]     # signal -> why its last sample was refused

    @property
    def cia402_state(self) -> cia402.Cia402State: ...


Report = Callable[[DiagnosticLevel, "str | None", str], object]
Fault = Callable[[str, str, str], None]


class SafePretensionPolicy:
    """Safe pretension, latch and following policy of one bus (module docstring).

    ``drives``: the winch records by name (the policy keeps the mapping, not a copy).
    State, read by the bridge: ``accepting`` (False while a latched fault waits for
    recovery), ``latched_reason``, ``feedback_fault_latched`` (one of the latched faults is
    a feedback fault), ``input_fault_reason``, ``following``, and the counters
    ``limited_commands``, ``implausible_samples``, ``dropped_samples``, ``stamped_samples``,
    ``unstamped_samples``.
    """

    def __init__(self, config: BridgeConfig, drives: Mapping[str, WinchRecord], *,
                 report: Report, fault: Fault, clock: Callable[[], float] = time.monotonic,
                 frame_clock: Callable[[], float] = time.time):
        self.config = config
        self._drives = drives
        self._report = report
        self._fault = fault
        self.clock = clock
        #: SYNC periods of motion credit at most (the feedback timeout's)
        self.most_credit = max(1, int(config.feedback_timeout / config.sync_period + 1e-9))
        #: The SYNCs sent (:meth:`sync_sent`), to label each TPDO by its reception stamp.
        self.sent_syncs = SentSyncs(config.sync_period, 4 * self.most_credit + 16,
                                    frame_clock=frame_clock, clock=clock)
        self.reset()

    def reset(self) -> None:
        """A new session (start()): nothing accepted, nothing latched, nothing counted."""
        self.accepting = False
        self.latched_reason = ""
        self.feedback_fault_latched = False  # the shaft / drum readings are not trusted
        self.input_fault_reason = ""
        self.input_fault_time = -math.inf   # commands must be newer than this
        self.following = False
        self.limited_commands = 0           # commands clamped into the window or rate-limited
        self.implausible_samples = 0        # samples refused as faster than max_speed
        self.dropped_samples = 0            # second samples of a signal in one SYNC interval
        self.stamped_samples = 0            # samples labelled by their frame's reception stamp
        self.unstamped_samples = 0          # by the interval they were processed in instead
        self.unstamped_reported = False     # the fall-back of every sample was reported
        # (winch, signal) -> the readings refused far off since its last sample taken, the
        # most recently seen last (check_feedback).
        self._refused: dict[tuple[str, str], list[RefusedReading]] = {}
        # The SYNCs of an earlier session: the pause since the last of them is no time the
        # drive had between two samples (the references are read again, start_from).
        self.sent_syncs.clear()

    # ---------------------------------------------------------------- acceptance
    def start_accepting(self) -> None:
        """Bring-up done: commands are accepted unless a fault latched meanwhile."""
        self.accepting = not self.latched_reason

    def refuse(self) -> None:
        """Commands refused (halt, shutdown, a recovery in progress)."""
        self.accepting = False

    def clear_latch(self) -> None:
        """A recovery starts: the latched fault is cleared, commands stay refused."""
        self.accepting = False
        self.latched_reason = ""
        self.feedback_fault_latched = False

    def resume(self) -> None:
        """Recovered: commands accepted again, followed once every winch has one newer than
        now."""
        self.accepting = True
        self.input_fault_time = self.clock()
        self.input_fault_reason = ""

    def stop(self) -> None:
        self.accepting = False
        self.following = False

    # ---------------------------------------------------------------- commands
    def accept_commands(self, shaft_angles: Mapping[str, object], running: bool) -> bool:
        """Take commanded shaft angles theta_c (rad) of some winches; True when they are
        followed (``running``: the bridge is RUNNING). An unknown winch raises CommandError;
        a non-finite angle, or one outside the 32-bit target range, raises CommandError after
        an input fault (every winch to safe pretension); then no angle is taken."""
        now = self.clock()
        for name in shaft_angles:
            if name not in self._drives:
                raise CommandError(name, f"no such winch on this bus (has {list(self._drives)})")
        values: dict[str, float] = {}
        for name, angle in shaft_angles.items():
            problem = ""
            try:
                value = float(angle)
            except (TypeError, ValueError):
                value, problem = math.nan, f"not a number: {angle!r}"
            if not problem and not math.isfinite(value):
                problem = f"not finite: {value}"
            if not problem:
                try:
                    counts = self._drives[name].config.counts_from_shaft_angle(value)
                except OverflowError:   # finite in rad, not in counts (e.g. 1e306 rad)
                    counts = None
                if counts is None or not INT32_MIN <= counts <= INT32_MAX:
                    problem = f"{value} rad is outside the 32-bit target position range"
            if problem:
                self.input_fault(f"rejected command for {name}: {problem}")
                raise CommandError(name, problem)
            values[name] = value
        for name, value in values.items():
            drive = self._drives[name]
            drive.command_angle = value
            drive.command_time = now
        return self.following_possible(running, now)

    def following_possible(self, running: bool, now: float | None = None) -> bool:
        """Whether every winch may follow its command at ``now`` (default: the clock)."""
        if not running or not self.accepting or self.latched_reason:
            return False
        now = self.clock() if now is None else now
        for drive in self._drives.values():
            if (drive.command_time is None or drive.command_time <= self.input_fault_time
                    or now - drive.command_time > self.config.command_timeout
                    or not drive.enabled):
                return False
        return True

    def update(self, running: bool) -> bool:
        """Whether every winch follows its command this cycle (else: safe pretension). A
        winch whose command went stale while following is an input fault."""
        now = self.clock()
        running = running and self.accepting and not self.latched_reason
        following = running and self.following_possible(True, now)
        if running and self.following and not following and not self.input_fault_reason:
            stale = [drive.name for drive in self._drives.values()
                     if drive.command_time is None
                     or now - drive.command_time > self.config.command_timeout]
            self.input_fault(f"stale command for {', '.join(stale)}: none for more than "
                             f"{self.config.command_timeout} s")
        if following and not self.following:
            self.input_fault_reason = ""
            self._report(DiagnosticLevel.OK, None, "following commands on every winch")
        self.following = following
        for drive in self._drives.values():
            drive.holding_safe = not following
        return following

    def reason(self, phase: str, running: bool) -> str:
        """Why safe pretension is held ("" while following); ``phase`` names the bridge's."""
        if self.following:
            return ""
        if self.latched_reason:
            return self.latched_reason
        if self.input_fault_reason:
            return self.input_fault_reason
        if not running:
            return f"bridge {phase}"
        return "waiting for a fresh command of every winch"

    # ---------------------------------------------------------------- safe pretension
    def stop_following(self) -> None:
        """Safe pretension from the next cycle on (the cycle recomputes it every period)."""
        self.following = False
        for drive in self._drives.values():
            drive.holding_safe = True

    def latch(self, reason: str, *, feedback: bool = False) -> None:
        """A fault: safe pretension on every winch, commands refused until recovery; the
        first reason is kept and reported with the safe angle of every winch. ``feedback``:
        a feedback fault (:func:`is_feedback_fault`), kept in ``feedback_fault_latched``
        until the recovery and reported in the bridge's status (the readings are in doubt:
        the operator checks the encoders before recover()); safe pretension follows the drum
        all the same (:meth:`_window_drum` says why)."""
        self.accepting = False
        self.feedback_fault_latched = self.feedback_fault_latched or feedback
        self.stop_following()
        if self.latched_reason:
            return
        self.latched_reason = reason
        targets = []
        for drive in self._drives.values():
            drum = drive.drum_reference
            if math.isfinite(drum):
                targets.append(f"{drive.name} -> {drive.config.safe_shaft_angle(drum):.4f} rad")
        self._report(DiagnosticLevel.WARN, None,
                     f"safe pretension on every winch ({reason}); commands refused until "
                     f"recover(); {', '.join(targets)}")

    def input_fault(self, reason: str) -> None:
        """Bad or stale input: safe pretension until every winch has a newer, fresh command."""
        self.input_fault_reason = reason
        self.input_fault_time = self.clock()
        self.stop_following()
        self._report(DiagnosticLevel.ERROR if "rejected" in reason else DiagnosticLevel.WARN,
                     None, f"{reason}; safe pretension on every winch until fresh commands")

    # ---------------------------------------------------------------- targets
    def update_targets(self, following: bool) -> None:
        """This cycle's target of every winch (:meth:`update_target`)."""
        for drive in self._drives.values():
            self.update_target(drive, following)

    def update_target(self, drive: WinchRecord, following: bool) -> None:
        """This cycle's target of one drive, bounded whatever the feedback says: the desired
        target is clamped into the force window (J-3 eq. (5), static term) at the window's
        drum angle (:meth:`_window_drum`: the last plausible drum angle, reached at no more
        than ``max_speed``), and the target moves towards it from the last target sent by at
        most one rate-limited step."""
        last = drive.target_counts
        if last is None:
            return   # nothing is sent before position and drum were read (start_from)
        config = drive.config
        period = self.config.sync_period
        step = config.counts_step(config.max_speed, period)
        drum = self._window_drum(drive, step)
        self._watch_window_lag(drive, drum, step)
        window = config.target_window_counts(drum)
        if drive.cia402_state is not cia402.Cia402State.OPERATION_ENABLED:
            # Resume from where the drive is (bumpless enable), as far as it plausibly is; a
            # drive the bridge had enabled may still act on the target: keep it in the window.
            desired = drive.shaft_reference
            if drive.supervised:
                desired = min(max(desired, window[0]), window[1])
        elif following:
            desired = config.counts_from_shaft_angle(drive.command_angle)
            clamped = min(max(desired, window[0]), window[1])
            if clamped != desired or abs(clamped - last) > step:
                self.limited_commands += 1
                self._report(DiagnosticLevel.WARN, drive.name,
                             f"command of {drive.name} limited: its target moves at most "
                             f"{config.max_speed:g} rad/s and stays in the force window "
                             f"[{config.force_min:g}, {config.force_max:g}] N at the drum angle")
            desired = clamped
        else:
            desired = self._safe_pretension_target(drive, window, drum)
        desired = min(max(desired, INT32_MIN), INT32_MAX)   # 0x607A is an INTEGER32
        drive.target_counts = last + min(step, max(-step, desired - last))
        # The drum angle the target stands for. In safe pretension a step the cap cut short
        # (the drum's step and the ramp's together) keeps its lag: the target stands for the
        # drum angle it would have followed had it not been capped, so the next cycles go on
        # chasing the drum instead of taking the lag as a new spring deflection.
        lag = 0 if following or not drive.supervised else desired - drive.target_counts
        drive.target_drum_angle = drum - lag * drive.config.position_scale
        drive.window_drum_angle = drum

    def _window_drum(self, drive: WinchRecord, step: int) -> float:
        """The drum angle this cycle's force window (and safe pretension) is taken at: the
        last plausible drum angle, reached from the last cycle's at no more than one
        ``max_speed`` step (``step`` counts of the shaft, in drum radians).

        Why rate-limited: the window (J-3 eq. (5), static term) moves with the drum, and the
        target moves at most one step a cycle; a window that also moves at most one step a
        cycle can always be kept by a target that was in it. The drum reference itself can
        move further in one cycle: a reading credited several SYNC periods after lost
        samples, or a burst of answers processed late. The window then follows it at
        ``max_speed``, as the drive could, instead of jumping; until it has caught up, the
        force at the new reference is what a rate-limited drive can do.

        Also while a feedback fault is latched: a held window (or a target ramping at
        ``safe_ramp_speed`` only) lets the true spring force run away as soon as the drum
        really turns (a stale position TPDO while the platform moves: 58 N and rising at
        f_max 50 N in review). The accepted cost: drum frames that pass plausibility, forged
        or broken, drag the shaft at up to ``max_speed`` (10 rad in 0.5 s on the test rig)."""
        reference = drive.drum_reference
        previous = drive.window_drum_angle
        if not math.isfinite(previous):
            return reference
        reach = step * abs(drive.config.position_scale)
        return previous + min(reach, max(-reach, reference - previous))

    def _watch_window_lag(self, drive: WinchRecord, drum: float, step: int) -> None:
        """The lag of the window's drum angle behind the drum reference, watched: a drum that
        stays more than one step ahead of what the window (and so a rate-limited target) can
        follow for longer than ``feedback_timeout``, or gets further ahead than the feedback
        timeout's motion, is a feedback fault ("implausible drum angle": the drum moves
        faster than the drive can follow). Reported once an episode. An honest drum stays
        within one step, at max_speed too; a burst of answers processed late, or a drum walk
        creeping within the resolution, does not (J-3 eq. (5): the force at the reference
        leaves [f_min, f_max] while the window lags)."""
        config = drive.config
        one_step = step * abs(config.position_scale)
        lag = abs(drive.drum_reference - drum)
        if not lag > one_step * (1.0 + 1e-9):
            drive.window_lag_since = math.nan
            return
        now = self.clock()
        if math.isnan(drive.window_lag_since):
            drive.window_lag_since = now
        elif drive.window_lag_since == -math.inf:
            return                                   # reported in this episode
        lagging = now - drive.window_lag_since
        farthest = config.max_speed * self.config.feedback_timeout
        if lagging > self.config.feedback_timeout or lag > farthest:
            drive.window_lag_since = -math.inf
            self._fault(drive.name, "implausible drum angle",
                        f"feedback fault: the drum reference ran {lag:.4g} rad ahead of what "
                        f"a target moving at {config.max_speed:g} rad/s can follow, for "
                        f"{lagging * 1e3:.0f} ms (the drum moves faster than the drive can)")

    def _safe_pretension_target(self, drive: WinchRecord, window: tuple[int, int],
                                drum: float) -> int:
        """The desired target towards safe pretension: the spring deflection theta_s - theta_w
        of the last target sent ramps at ``safe_ramp_speed`` towards the safe one, f_safe /
        k_theta_r + theta_0 (J-3 eq. (7)), and the target follows ``drum``, the drum angle of
        this cycle's window (:meth:`_window_drum`: the drum reference reached at no more than
        ``max_speed``).

        Why the drum: the spring force is k_theta_r (theta_s - theta_w - theta_0) (J-3 eq. (5),
        static term), so the force window moves with the drum, at up to ``max_speed``; a
        target ramping at ``safe_ramp_speed`` alone lags a drum turning faster and leaves the
        window. Carried along with the drum (the window's drum angle against the one the last
        target was computed at), the last target keeps its force, and only the force ramps.
        The caller caps the step from the last target at one ``max_speed`` step, as far as
        the window's drum angle moves in a cycle, so the window stays reachable. The accepted
        cost: a slow forged drum walk within plausibility
        drags the shaft at up to ``max_speed``; the spring force at the window's drum angle
        stays within [f_min, f_max] all the same. (A drum turning at nearly ``max_speed`` the
        way the ramp goes leaves the ramp only the rest of the step: the force ramps slower,
        within the window.)

        Inside the ``window`` the ramped deflection stays inside (safe pretension lies
        strictly inside): the clamp only undoes rounding. From outside it (a slack cable after
        bring-up) the force ramps towards the window, never pulled into it faster."""
        config = drive.config
        # The last target carried along with the drum (its deflection, its force kept).
        followed = drive.target_counts + ((drum - drive.target_drum_angle)
                                          / config.position_scale)
        safe = (config.safe_shaft_angle(drum) - config.position_offset) / config.position_scale
        ramp = config.counts_step(self.config.safe_ramp_speed, self.config.sync_period)
        desired = round(followed + min(ramp, max(-ramp, safe - followed)))
        # The window, widened to the last target followed when that is outside it.
        low, high = min(window[0], round(followed)), max(window[1], round(followed))
        return min(max(desired, low), high)

    # ---------------------------------------------------------------- feedback
    def sync_sent(self, number: int) -> None:
        """SYNC ``number`` (the count of SYNCs sent, this one included) is transmitted now."""
        self.sent_syncs.record(number)

    def start_from(self, drive: WinchRecord, position_counts: int, drum_angle: float,
                   sync_index: int) -> None:
        """Bring-up read the drive's position and drum angle (by SDO): the first target is
        the position (enabling does not jump), and both are the first plausible references
        every later sample is judged against."""
        now = self.clock()
        drive.target_counts = int(position_counts)
        drive.shaft_reference = int(position_counts)
        drive.shaft_reference_time = drive.drum_reference_time = now
        drive.shaft_reference_sync = drive.drum_reference_sync = sync_index
        drive.shaft_reference_origin = drive.drum_reference_origin = sync_index
        drive.shaft_reference_floor = drive.drum_reference_floor = sync_index
        drive.drum_reference = drive.target_drum_angle = float(drum_angle)
        drive.window_drum_angle = float(drum_angle)
        for signal in (SHAFT, DRUM):                 # new references: nothing refused yet
            self._refused.pop((drive.name, signal), None)

    def check_feedback(self, drive: WinchRecord, received: float, sync_index: int, *,
                       shaft_counts: int | None = None, drum_angle: float | None = None,
                       frame_time: float | None = None, source: str = "",
                       latching: bool = True) -> bool:
        """Judge one sample of a drive's shaft position (counts) and / or drum angle (rad),
        processed at ``received`` (clock time) in SYNC interval ``sync_index`` (the count of
        SYNCs sent), from a CAN frame stamped ``frame_time`` on reception (python-can's
        ``Message.timestamp``; None: not known), from ``source`` (named in the fault). All
        plausible: they become the references (True). Else the references stay, the sample is
        refused, reported and (``latching``: the bridge is up) latched as a fault of the
        winch. Before :meth:`start_from` nothing is judged or taken.

        The references bound every target: the force window of J-3 eq. (5) (static term) is
        taken at the drum reference and safe pretension, J-3 eq. (7), is computed from it
        (:meth:`update_target`); so a reference must never move faster than the drum can.

        The sample's SYNC interval (the SYNC it answered, or a later one when it came late) is
        the latest SYNC sent before its frame was received (:meth:`SentSyncs.answered`), else,
        without a usable stamp, ``sync_index``. Labelled by reception, the answers that the
        bridge processes late (its process held up) keep the intervals they arrived in, one
        SYNC apart, instead of bunching up in the interval they are processed in. The label
        is never above ``sync_index``, so a stamp buys no credit that the processing interval
        would not; and never below the reference's: a label out of order (the frame clock
        stepped, or the reference was labelled by its processing interval) counts as the
        reference's interval, where a sample that moved is dropped (below). Any sender can
        choose when its frames are received, and so their labels, as it could choose the
        intervals they are processed in: the walk of forged frames is bounded as before.

        Plausible: moved no further than max_speed allows over the SYNC periods since the
        reference (at least one, at most the feedback timeout's): the larger of the count of
        SYNCs between and the time between sending them in nominal periods. A drive in cyclic
        synchronous position samples on each SYNC and moves by at most one rate-limited target
        step per SYNC, while a drive catching up its following error after a SYNC sent late,
        or a drum turned by the cable meanwhile, moves as far as the time allows.

        That credit is for samples lost, not for samples refused. It grows with every SYNC
        of a refusal too, by count and, with SYNCs sent late (the cycle thread held up), by
        time: a reading that jumps and stays off (an encoder that lost a multi-turn count, a
        drive re-zeroed, a forged TPDO repeated) by less than the feedback timeout's motion
        was taken once that much time had passed (250 ms for 5 rad at 20 rad/s, fewer SYNCs
        when they went out late), its mark no longer kept recover() refused, and safe
        pretension dragged the shaft after it at ``max_speed``. So a sample refused by more
        than two periods' motion (and the resolution) beyond its reach is remembered as a
        refused reading (:class:`RefusedReading`; the last :data:`REFUSED_READINGS_KEPT` of
        each signal, until a sample of it is taken), and a later sample that continues one
        is refused too, plausible from the reference or not. A sample c periods of credit
        after the reading (:meth:`_motion_credit`) continues it when it is

        * within what ``max_speed`` allows over those c periods (it could have become it),
          the reading refused by e, more than twice that. No true sample continues a
          reading seen once so: the drum was within the reference's credit when the
          reading was refused e beyond it, and turned by at most c periods' motion since,
          so it is more than e - c periods' motion from the reading;
        * or, whatever c, within one period's motion of a reading seen more than once, or
          within the resolution of one seen once: the reading stays. After a hold-up (a
          SYNC sent long after the last: 95 ms was seen on a loaded 2-core machine) 2c
          periods' motion covers e, and a reading stuck off was taken after it. A true
          sample lands there only where the fault foretold the drum would stand; after a
          glitch seen once (a few steps ahead on its path), only to within the resolution.

        A sample that continues a reading carries it on (the reading's value and interval
        become the sample's, unless it is of an earlier interval; the larger excess; seen
        more than once), and so does one refused beyond its reach anyway within one period's
        motion of it (the reading seen again); a refused one that continues none is a new
        reading when refused far enough. A near miss (refused by no more than two periods'
        motion beyond its reach: the drum a step or two ahead of the credit) is remembered
        by nothing and judged by the credit as before, so the drum is followed after a
        glitch, or a glitch and then a near miss, however it turns. In the interval a
        reading was first refused in no credit grew since: a sample there is judged by its
        reach alone, as before (a true answer processed after a burst of forged frames
        walking towards it is taken).

        The accepted costs. A reading that jumps by no more than two periods' motion beyond
        its reach and stays is taken once the credit covers it (three periods' motion in all
        with a sample every SYNC: 0.3 rad at 20 rad/s and 5 ms, 2.4 N at 8 N/rad). One that
        moves with a turning drum (an offset encoder), seen again only more than about
        e / (2 ``max_speed``) later (a hold-up, samples lost: 0.12 s for 5 rad) and by more
        than the resolution or, if seen before, a period's motion from where it was, is
        taken once the credit covers it, as a jump during a hold-up is: a true drum could be
        there. One that moves between two samples further than ``max_speed`` allows (no drum
        does: a noisy or a fast forged reading) continues nothing and is taken where it comes
        within the reference's reach, as any plausible frame is; so is one alternating among
        more than :data:`REFUSED_READINGS_KEPT` false readings.

        The other way round, a true drum is held, refused for good, when its reading
        continues a refused one: when the reference lags it by more than two periods' motion
        beyond the credit (the encoder repeated its last value for a few samples while the
        drum turned: 3 at 0.9 ``max_speed``, 6 at half; the credit no longer catches up with
        it), or when it lands on a reading refused far off and seen twice (the fault
        foretold where the drum would stand). Each true sample then continues the one
        before, so the signal stays refused and latched, the window held while the drum
        turns, until stop() and start() read it again, as a reading off by more than the
        feedback timeout's motion always was. Such a lag and an offset reading on a turning
        drum look the same; none is taken back silently (a reading back near the reference
        may be an offset one that the drum turned past it).

        A second sample of a signal in one SYNC interval that moved is dropped (counted in
        ``dropped_samples``): a drive answers each SYNC once, so one of the two answered an
        earlier SYNC and arrived late. The reference then counts from one SYNC earlier, once
        per dropped sample, but never from before the reference it replaced (the earliest SYNC
        it can have answered): a burst of repeats buys no more credit than the SYNCs that
        passed. A second sample that moved by no more than the resolution is taken (True, the
        reading is fresh) but the reference stays the interval's first value: the later ones
        are judged against it, so that within one SYNC interval the reference moves by at
        most the resolution in total (frames that each crept by just under the resolution,
        forty an interval, walked it 1.8 times as fast as ``max_speed``).

        Counted in ``stamped_samples`` / ``unstamped_samples`` by how the sample was
        labelled; the first :data:`UNSTAMPED_WARN_AFTER` samples all labelled by their
        processing interval (no frame's stamp usable: an interface stamping in another
        clock) are reported once (WARN)."""
        if drive.shaft_reference is None:
            return False
        config = drive.config
        period = self.config.sync_period
        label = self.sent_syncs.answered(frame_time, sync_index)
        if label is None:
            label = sync_index
            self.unstamped_samples += 1
            if (not self.stamped_samples and not self.unstamped_reported
                    and self.unstamped_samples >= UNSTAMPED_WARN_AFTER):
                self.unstamped_reported = True
                self._report(DiagnosticLevel.WARN, None,
                             f"no usable reception timestamp in the first "
                             f"{self.unstamped_samples} TPDO samples (an interface stamping "
                             "frames in another clock?): every sample is labelled by the SYNC "
                             "interval it is processed in, answers processed late may be "
                             "refused or dropped")
        else:
            self.stamped_samples += 1
        # (signal, value, reference, resolution, rad per unit, unit -> rad, reference SYNC,
        #  its credit origin, its floor)
        samples = []
        if shaft_counts is not None:
            samples.append((SHAFT, shaft_counts, drive.shaft_reference, 2,
                            abs(config.position_scale), config.shaft_angle_from_counts,
                            drive.shaft_reference_sync, drive.shaft_reference_origin,
                            drive.shaft_reference_floor))
        if drum_angle is not None:
            samples.append((DRUM, drum_angle, drive.drum_reference,
                            2.0 * abs(config.drum_angle.scale), 1.0, float,
                            drive.drum_reference_sync, drive.drum_reference_origin,
                            drive.drum_reference_floor))
        refused = {}
        continuing: set[str] = set()         # refused as continuing a refused reading
        repeated = []
        answered_in: dict[str, int] = {}     # signal -> the SYNC interval of this sample
        # signal -> (the refused reading it continues or None, how far beyond its reach it is
        # refused or None, how far is far enough to be remembered)
        readings_of: dict[str, tuple[RefusedReading | None, float | None, float]] = {}
        for (signal, value, reference, resolution, scale, to_rad, reference_sync, origin,
             floor) in samples:
            answered = answered_in[signal] = max(label, reference_sync)
            # A sample in the reference's own interval answered a later SYNC than the
            # reference did, which answered one after the reference before it (the floor).
            since = floor if answered == reference_sync else origin
            credit = self._motion_credit(since, answered)
            reach = config.max_speed * credit * period / scale + resolution
            one_step = config.max_speed * period / scale     # one SYNC period's motion
            distance = abs(value - reference)
            beyond = (distance - reach if not math.isfinite(value) or distance > reach
                      else None)
            continued = self._continued_reading(drive.name, signal, value, answered,
                                                one_step, resolution, refused=beyond is not None)
            if beyond is not None:
                refused[signal] = (f"{to_rad(value):.6g} rad, {distance * scale:.4g} rad from "
                                   f"the last plausible {to_rad(reference):.6g} rad, more than "
                                   f"{config.max_speed:g} rad/s allows in "
                                   f"{credit * period * 1e3:.1f} ms ({credit:.3g} SYNC periods)")
            elif continued is not None:
                continuing.add(signal)
                refused[signal] = (f"{to_rad(value):.6g} rad, {distance * scale:.4g} rad from "
                                   f"the last plausible {to_rad(reference):.6g} rad, continuing "
                                   f"the reading {to_rad(continued.value):.6g} rad refused "
                                   "before")
            elif reference_sync == answered and abs(value - reference) > resolution:
                repeated.append(signal)
            readings_of[signal] = (continued, beyond, 2.0 * one_step + resolution)
        if not refused and repeated:
            for signal in repeated:
                _credit_one_sync_back(drive, signal)
            self.dropped_samples += 1
            self._report(DiagnosticLevel.WARN, drive.name,
                         f"{' and '.join(repeated)} of {drive.name} sampled twice in one SYNC "
                         f"interval: the later sample dropped")
            return False
        if not refused:
            for signal, value, *_rest in samples:
                prefix = _FIELD_PREFIX[signal]
                answered = answered_in[signal]
                if getattr(drive, f"{prefix}_sync") == answered:
                    # In the reference's own interval (within the resolution of it): it
                    # answered a later SYNC than the reference, so it keeps the floor, like a
                    # dropped repeat; and the reference keeps the interval's first value.
                    _credit_one_sync_back(drive, signal)
                else:
                    setattr(drive, f"{prefix}_floor", getattr(drive, f"{prefix}_sync"))
                    setattr(drive, f"{prefix}_sync", answered)
                    setattr(drive, f"{prefix}_origin", answered)
                    setattr(drive, prefix, int(value) if signal == SHAFT else float(value))
                setattr(drive, f"{prefix}_time", received)
                drive.implausible.pop(signal, None)
                self._refused.pop((drive.name, signal), None)
            return True
        self.implausible_samples += 1
        drive.implausible.update(refused)
        for signal, value, *_rest in samples:
            if signal in refused and math.isfinite(value):
                self._remember_refused(drive.name, signal, value, answered_in[signal],
                                       *readings_of[signal])
        for signal, why in refused.items():
            self._report(DiagnosticLevel.WARN, drive.name,
                         f"implausible {signal} of {drive.name} refused "
                         + ("(it continues a refused reading)" if signal in continuing else
                            f"(faster than {config.max_speed:g} rad/s)"))
            if latching:
                self._fault(drive.name, f"implausible {signal}",
                            f"feedback fault: implausible {signal} {why} ({source})")
        return False

    def _continued_reading(self, winch: str, signal: str, value: float, answered: int,
                           one_step: float, resolution: float, *,
                           refused: bool) -> RefusedReading | None:
        """The refused reading of ``signal`` that a sample ``value`` of SYNC interval
        ``answered`` continues, None if none (check_feedback says why these rules): within
        ``max_speed``'s motion over the c periods since it (``one_step`` a period), the
        reading refused by more than twice that; or, whatever c, within one period's motion
        of a reading seen more than once, or of any when the sample is ``refused`` beyond its
        reach anyway, or within the resolution of one seen once. A non-finite sample
        continues none."""
        for reading in reversed(self._refused.get((winch, signal), ())):
            if not refused and answered <= reading.first_sync:
                continue     # no credit grew since it was refused: judged by the reach alone
            periods = self._motion_credit(reading.sync, answered)
            moved = abs(value - reading.value)
            stays = one_step if reading.repeated or refused else 0.0
            if ((moved <= periods * one_step + resolution
                 and reading.excess > 2.0 * periods * one_step + resolution)
                    or moved <= stays + resolution):
                return reading
        return None

    def _remember_refused(self, winch: str, signal: str, value: float, answered: int,
                          continued: RefusedReading | None, beyond: float | None,
                          far: float) -> None:
        """A finite sample of ``signal`` refused, ``beyond`` its reach (None: within it,
        refused as continuing ``continued``): it carries on the reading it continues (a
        sample of an earlier interval, processed late, moves it not), or, refused more than
        ``far`` beyond its reach, is a new one; the least recently seen dropped."""
        readings = self._refused.setdefault((winch, signal), [])
        if continued is not None:
            readings.remove(continued)
            if answered >= continued.sync:
                continued.value, continued.sync = value, answered
            if beyond is not None:
                continued.excess = max(continued.excess, beyond)
            continued.repeated = True
            readings.append(continued)
        elif beyond is not None and beyond > far:
            readings.append(RefusedReading(value, answered, answered, beyond))
        del readings[:-REFUSED_READINGS_KEPT]

    def _motion_credit(self, since: int, answered: int) -> float:
        """SYNC periods of motion a sample of SYNC interval ``answered`` is credited against a
        reference whose credit counts from SYNC ``since``: the larger of the SYNCs between and
        the monotonic time between sending the two in nominal periods (a SYNC sent late gives
        the drive that much longer), at least one, at most the feedback timeout's."""
        elapsed = self.sent_syncs.periods_between(since, answered)
        credit = max(answered - since, 1, elapsed if elapsed is not None else 0.0)
        return min(credit, self.most_credit)
