"""Safety supervisor of one winch force controller.

Implements the safety rules of DESIGN.md for the inner loop of J-3:

* the commanded shaft angle theta_c is limited so that the commanded spring deflection
  theta_c - theta_w^fp - theta_0 never asks for a force k_theta_r * deflection outside
  [f_min, f_max] (the static restoring term m_1 of J-3 eq. (4)/(5));
* stale winch state, stale target force f_c, non-finite input or an engaged e-stop put the
  controller in safe mode: it holds the safe pretension with the simple feedforward (7),
  theta_c = theta_w + f_safe / k_theta_r + theta_0, from the last good drum angle;
* input stamped further ahead of the receiver's clock than ``future_stamp_tolerance`` is bad
  input (rejected, safe mode): a stamp from the future must neither keep a stale input looking
  fresh nor make every later, correctly stamped input look backwards. Freshness is judged by
  the receipt time as well as by the stamp;
* a winch state whose drum angle moved further from the last plausible one than the drum can
  turn at ``max_drum_speed`` (or whose shaft angle moved further than the drum plus the widest
  commanded deflection change allow) is a feedback fault: rejected, safe mode, reported. It is
  not latched here (the drive bridge latches its own): safe mode lasts until a reading is
  plausible against the last plausible one again, then ``recovery_time``;
* safe mode is left only once every input has been fresh and finite (and the e-stop released)
  without interruption for ``recovery_time``.

Reasons are short strings for /diagnostics and WinchControllerState.reason; measured figures
go in parentheses (the node logs a reason without them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from reathm_winch_driver.config import SafetyConfig
from reathm_winch_driver.feedforward import shaft_angle_for_force

__all__ = ["SafetyStatus", "SafetySupervisor"]

REASON_ESTOP = "e-stop engaged"
REASON_NO_STATE = "no winch state yet"
REASON_STALE_STATE = "winch state stale"
REASON_BAD_STATE = "non-finite winch state"
REASON_FUTURE_STATE = "winch state stamped ahead of the clock"
REASON_IMPLAUSIBLE_DRUM = ("implausible drum angle jump: feedback fault, pretension held from "
                           "the last plausible drum angle")
REASON_IMPLAUSIBLE_SHAFT = ("implausible shaft angle jump: feedback fault, pretension held from "
                            "the last plausible drum angle")
REASON_NO_TARGET = "no target force yet"
REASON_STALE_TARGET = "target force stale"
REASON_BAD_TARGET = "non-finite target force"
REASON_FUTURE_TARGET = "target force stamped ahead of the clock"
REASON_BAD_TIME = "non-finite or backward time"
REASON_RECOVERING = "recovering: inputs good, waiting recovery_time"


def _seconds(age: float) -> str:
    """An age for a reason: milliseconds shown, huge ones (a far-off stamp) in short form."""
    return f"{age:.3f}" if abs(age) < 1e6 else f"{age:.3g}"


@dataclass(frozen=True, slots=True)
class SafetyStatus:
    """Outcome of one supervision step."""

    safe_mode: bool
    reasons: tuple[str, ...]


class SafetySupervisor:
    """Tracks freshness, finiteness and plausibility of the controller's inputs and bounds
    its command.

    ``max_drum_speed`` (rad/s), ``max_shaft_deflection_change`` (rad) and ``sample_period``
    (s) set the feedback plausibility check (infinite: no check): a drum angle is plausible if
    it lies within ``max_drum_speed * (elapsed + sample_period)`` of the last plausible one
    (``elapsed`` from that sample's stamp, so the reach grows while readings are missing or
    rejected), a shaft angle if it lies within that reach plus ``max_shaft_deflection_change``
    of the last plausible shaft angle.
    """

    def __init__(self, config: SafetyConfig, *, max_drum_speed: float = math.inf,
                 max_shaft_deflection_change: float = math.inf, sample_period: float = 0.0):
        if not max_drum_speed > 0.0:
            raise ValueError(f"max_drum_speed must be > 0, got {max_drum_speed}")
        if not max_shaft_deflection_change >= 0.0:
            raise ValueError("max_shaft_deflection_change must be >= 0, "
                             f"got {max_shaft_deflection_change}")
        if not (math.isfinite(sample_period) and sample_period >= 0.0):
            raise ValueError(f"sample_period must be finite and >= 0, got {sample_period}")
        self.config = config
        self.max_drum_speed = float(max_drum_speed)
        self.max_shaft_deflection_change = float(max_shaft_deflection_change)
        self.sample_period = float(sample_period)
        self._state_time = -math.inf          # acquisition time of the last good winch state
        self._state_receipt = -math.inf       # receipt time of the last good winch state
        self._state_rejection: str | None = None   # why the last winch state was rejected
        self._target_time = -math.inf         # stamp of the last good f_c
        self._target_receipt = -math.inf      # receipt time of the last good f_c
        self._target_rejection: str | None = None  # why the last f_c was rejected
        self._estop = False
        self._clock = -math.inf               # the latest time evaluated
        self._good_since = math.nan           # time from which every input has been good
        self._safe_mode = True                # start safe: nothing is known yet
        self.last_good_drum_angle = math.nan
        self.last_good_shaft_angle = math.nan
        self.feedback_faults = 0              # implausible winch states rejected so far
        self.future_stamps = 0                # inputs rejected for a stamp ahead of the clock

    # ---------------------------------------------------------------- inputs
    @property
    def estop(self) -> bool:
        return self._estop

    def set_estop(self, engaged: bool) -> None:
        """Engage or release the e-stop (/reathm/estop)."""
        self._estop = bool(engaged)

    def _future(self, stamp: float, receipt_time: float, reason: str) -> str | None:
        """The rejection reason if ``stamp`` leads ``receipt_time`` by more than the tolerance."""
        lead = stamp - receipt_time
        if lead > self.config.future_stamp_tolerance:
            self.future_stamps += 1
            return (f"{reason} ({lead:.6g} s ahead, future_stamp_tolerance "
                    f"{self.config.future_stamp_tolerance:g} s)")
        return None

    def _implausible(self, time: float, drum_angle: float, shaft_angle: float) -> str | None:
        """The rejection reason if the sample jumps further than the drum can move."""
        if self._state_time == -math.inf or self.max_drum_speed == math.inf:
            return None                       # no check, or nothing to compare the first with
        elapsed = time - self._state_time
        reach = self.max_drum_speed * (elapsed + self.sample_period)
        jump = abs(drum_angle - self.last_good_drum_angle)
        if not jump <= reach:
            self.feedback_faults += 1
            return (f"{REASON_IMPLAUSIBLE_DRUM} ({jump:.6g} rad in {elapsed:.6g} s, "
                    f"max_drum_speed {self.max_drum_speed:g} rad/s)")
        jump = abs(shaft_angle - self.last_good_shaft_angle)
        if not jump <= reach + self.max_shaft_deflection_change:
            self.feedback_faults += 1
            return (f"{REASON_IMPLAUSIBLE_SHAFT} ({jump:.6g} rad in {elapsed:.6g} s, allowed "
                    f"{reach + self.max_shaft_deflection_change:.6g} rad)")
        return None

    def note_state(self, time: float, drum_angle: float, shaft_angle: float,
                   measured_force: float, receipt_time: float | None = None) -> bool:
        """Record one winch state sample stamped ``time`` and received at ``receipt_time``
        (default ``time``); returns True if it is usable: finite, not backwards, not stamped
        ahead of its receipt by more than ``future_stamp_tolerance`` and plausible."""
        receipt = time if receipt_time is None else receipt_time
        if not (math.isfinite(time) and math.isfinite(receipt)) or time < self._state_time:
            self._state_rejection = REASON_BAD_TIME
            return False
        rejection = self._future(time, receipt, REASON_FUTURE_STATE)
        if rejection is None and not (math.isfinite(drum_angle) and math.isfinite(shaft_angle)
                                      and math.isfinite(measured_force)):
            rejection = REASON_BAD_STATE
        if rejection is None:
            rejection = self._implausible(time, drum_angle, shaft_angle)
        self._state_rejection = rejection
        if rejection is not None:
            return False
        self._state_time = time
        self._state_receipt = receipt
        self.last_good_drum_angle = drum_angle
        self.last_good_shaft_angle = shaft_angle
        return True

    def note_target(self, stamp: float, target_force: float,
                    receipt_time: float | None = None) -> bool:
        """Record the target force f_c stamped ``stamp`` and received at ``receipt_time``
        (default ``stamp``); returns True if it is usable (finite, not stamped ahead of its
        receipt by more than ``future_stamp_tolerance``, not older than ``target_timeout`` on
        receipt). An f_c older than the newest one taken is used, its freshness is that of
        the newest."""
        receipt = stamp if receipt_time is None else receipt_time
        if not math.isfinite(receipt):
            rejection: str | None = REASON_BAD_TIME
        elif not (math.isfinite(stamp) and math.isfinite(target_force)):
            rejection = REASON_BAD_TARGET
        else:
            rejection = self._future(stamp, receipt, REASON_FUTURE_TARGET)
            if rejection is None and not receipt - stamp <= self.config.target_timeout:
                rejection = f"{REASON_STALE_TARGET} ({_seconds(receipt - stamp)} s old on receipt)"
        self._target_rejection = rejection
        if rejection is not None:
            return False
        self._target_time = max(self._target_time, stamp)
        self._target_receipt = receipt
        return True

    # ---------------------------------------------------------------- supervision
    def _received_ahead(self, time: float, receipt: float, reason: str) -> list[str]:
        """A receipt time ahead of the evaluating clock (two clocks disagree): bad input until
        an input with a sane receipt time replaces it."""
        lead = receipt - time
        if lead > self.config.future_stamp_tolerance:
            return [f"{reason} ({_seconds(lead)} s ahead on receipt, future_stamp_tolerance "
                    f"{self.config.future_stamp_tolerance:g} s)"]
        return []

    def evaluate(self, time: float) -> SafetyStatus:
        """Decide, at ``time`` (the receiver's clock), whether the controller must hold the
        safe pretension. A clock that went backwards counts as a bad time for this step."""
        reasons: list[str] = []
        config = self.config
        if not math.isfinite(time):
            reasons.append(REASON_BAD_TIME)
        else:
            if time < self._clock:
                reasons.append(REASON_BAD_TIME)
            self._clock = time
        if self._estop:
            reasons.append(REASON_ESTOP)
        if self._state_rejection is not None:
            reasons.append(self._state_rejection)
        if self._state_time == -math.inf:
            if self._state_rejection is None:
                reasons.append(REASON_NO_STATE)
        else:
            age = max(time - self._state_time, time - self._state_receipt)
            if not age <= config.state_timeout:
                reasons.append(f"{REASON_STALE_STATE} ({_seconds(age)} s old)")
            reasons.extend(self._received_ahead(time, self._state_receipt, REASON_FUTURE_STATE))
        if self._target_rejection is not None:
            reasons.append(self._target_rejection)
        elif self._target_time == -math.inf:
            reasons.append(REASON_NO_TARGET)
        else:
            age = max(time - self._target_time, time - self._target_receipt)
            if not age <= config.target_timeout:
                reasons.append(f"{REASON_STALE_TARGET} ({_seconds(age)} s old)")
            reasons.extend(self._received_ahead(time, self._target_receipt, REASON_FUTURE_TARGET))

        if reasons:
            self._good_since = math.nan
            self._safe_mode = True
            return SafetyStatus(True, tuple(dict.fromkeys(reasons)))
        if self._safe_mode:
            if math.isnan(self._good_since):
                self._good_since = time
            if time - self._good_since < config.recovery_time - 1e-9:
                return SafetyStatus(True, (REASON_RECOVERING,))
            self._safe_mode = False
        return SafetyStatus(False, ())

    # ---------------------------------------------------------------- command bounds
    def clamp_target(self, target_force: float) -> float:
        """f_c limited to [f_min, f_max]."""
        return min(max(target_force, self.config.force_min), self.config.force_max)

    def limit_command(self, shaft_angle_command: float, position_feedforward: float,
                      spring_offset: float, spring_stiffness: float) -> float:
        """theta_c limited so that k (theta_c - theta_fp - theta_0) stays in [f_min, f_max].

        ``position_feedforward`` is the drum angle term of the active law (theta_w for (7), the
        predicted drum angle for (17) and (21)). A NaN command becomes the safe pretension's
        angle of eq. (7), theta_fp + f_safe / k_theta_r + theta_0, never NaN out.
        """
        def angle_for(force: float) -> float:   # J-3 eq. (7)
            return shaft_angle_for_force(force, position_feedforward, spring_stiffness,
                                         spring_offset)
        if math.isnan(shaft_angle_command):
            shaft_angle_command = angle_for(self.config.safe_pretension)
        lower = angle_for(self.config.force_min)
        upper = angle_for(self.config.force_max)
        return min(max(shaft_angle_command, lower), upper)

    def safe_command(self, drum_angle: float, spring_offset: float,
                     spring_stiffness: float) -> float:
        """Safe pretension by J-3 eq. (7): theta_w + f_safe / k_theta_r + theta_0.

        Uses ``drum_angle`` if finite, else the last good drum angle; NaN if none is known
        (the caller must then not send a command). It is the angle :meth:`limit_command`
        gives in place of a NaN command.
        """
        angle = drum_angle if math.isfinite(drum_angle) else self.last_good_drum_angle
        return self.limit_command(math.nan, angle, spring_offset, spring_stiffness)
