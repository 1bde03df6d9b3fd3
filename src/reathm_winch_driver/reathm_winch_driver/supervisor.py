"""Safety supervisor of one winch force controller.

Implements the safety rules of DESIGN.md for the inner loop of J-3:

* the commanded shaft angle theta_c is limited so that the commanded spring deflection
  theta_c - theta_w^fp - theta_0 never asks for a force k_theta_r * deflection outside
  [f_min, f_max] (the static restoring term m_1 of J-3 eq. (4)/(5));
* stale winch state, stale target force f_c, non-finite input or an engaged e-stop put the
  controller in safe mode: it holds the safe pretension with the simple feedforward (7),
  theta_c = theta_w + f_safe / k_theta_r + theta_0, from the last good drum angle;
* safe mode is left only once every input has been fresh and finite (and the e-stop released)
  without interruption for ``recovery_time``.

Reasons are short strings for /diagnostics and WinchControllerState.reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from reathm_winch_driver.config import SafetyConfig

__all__ = ["SafetyStatus", "SafetySupervisor"]

REASON_ESTOP = "e-stop engaged"
REASON_NO_STATE = "no winch state yet"
REASON_STALE_STATE = "winch state stale"
REASON_BAD_STATE = "non-finite winch state"
REASON_NO_TARGET = "no target force yet"
REASON_STALE_TARGET = "target force stale"
REASON_BAD_TARGET = "non-finite target force"
REASON_BAD_TIME = "non-finite or backward time"
REASON_RECOVERING = "recovering: inputs good, waiting recovery_time"


@dataclass(frozen=True, slots=True)
class SafetyStatus:
    """Outcome of one supervision step."""

    safe_mode: bool
    reasons: tuple[str, ...]


class SafetySupervisor:
    """Tracks freshness and finiteness of the controller's inputs and bounds its command."""

    def __init__(self, config: SafetyConfig):
        self.config = config
        self._state_time = -math.inf          # acquisition time of the last good winch state
        self._state_bad = False               # the last winch state received was non-finite
        self._target_time = -math.inf         # stamp of the last good f_c
        self._target_bad = False
        self._estop = False
        self._time_bad = False
        self._good_since = math.nan           # time from which every input has been good
        self._safe_mode = True                # start safe: nothing is known yet
        self.last_good_drum_angle = math.nan

    # ---------------------------------------------------------------- inputs
    @property
    def estop(self) -> bool:
        return self._estop

    def set_estop(self, engaged: bool) -> None:
        """Engage or release the e-stop (/reathm/estop)."""
        self._estop = bool(engaged)

    def note_state(self, time: float, drum_angle: float, shaft_angle: float,
                   measured_force: float) -> bool:
        """Record one winch state sample; returns True if it is usable (finite, not backwards)."""
        if not math.isfinite(time) or time < self._state_time:
            self._time_bad = True
            return False
        self._time_bad = False
        if not (math.isfinite(drum_angle) and math.isfinite(shaft_angle)
                and math.isfinite(measured_force)):
            self._state_bad = True
            return False
        self._state_bad = False
        self._state_time = time
        self.last_good_drum_angle = drum_angle
        return True

    def note_target(self, stamp: float, target_force: float) -> bool:
        """Record the target force f_c with its stamp; returns True if it is usable."""
        if not (math.isfinite(stamp) and math.isfinite(target_force)):
            self._target_bad = True
            return False
        self._target_bad = False
        self._target_time = max(self._target_time, stamp)
        return True

    # ---------------------------------------------------------------- supervision
    def evaluate(self, time: float) -> SafetyStatus:
        """Decide, at ``time``, whether the controller must hold the safe pretension."""
        reasons: list[str] = []
        config = self.config
        if not math.isfinite(time):
            reasons.append(REASON_BAD_TIME)
        if self._time_bad:
            reasons.append(REASON_BAD_TIME)
        if self._estop:
            reasons.append(REASON_ESTOP)
        if self._state_bad:
            reasons.append(REASON_BAD_STATE)
        elif self._state_time == -math.inf:
            reasons.append(REASON_NO_STATE)
        elif not time - self._state_time <= config.state_timeout:
            reasons.append(f"{REASON_STALE_STATE} ({time - self._state_time:.3f} s old)")
        if self._target_bad:
            reasons.append(REASON_BAD_TARGET)
        elif self._target_time == -math.inf:
            reasons.append(REASON_NO_TARGET)
        elif not time - self._target_time <= config.target_timeout:
            reasons.append(f"{REASON_STALE_TARGET} ({time - self._target_time:.3f} s old)")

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
        predicted drum angle for (17) and (21)).
        """
        base = position_feedforward + spring_offset
        lower = base + self.config.force_min / spring_stiffness
        upper = base + self.config.force_max / spring_stiffness
        return min(max(shaft_angle_command, lower), upper)

    def safe_command(self, drum_angle: float, spring_offset: float, spring_stiffness: float) -> float:
        """Safe pretension by J-3 eq. (7): theta_w + f_safe / k_theta_r + theta_0.

        Uses ``drum_angle`` if finite, else the last good drum angle; NaN if none is known
        (the caller must then not send a command).
        """
        angle = drum_angle if math.isfinite(drum_angle) else self.last_good_drum_angle
        command = angle + self.config.safe_pretension / spring_stiffness + spring_offset
        return self.limit_command(command, angle, spring_offset, spring_stiffness)
