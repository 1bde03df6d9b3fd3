"""Online estimators of the J-3 winch force controller (J-3 sections III-3, IV-A, IV-C, IV-D).

* :class:`WindowedLeastSquares` - eq. (14) over the last K buffered samples (IV-D a);
* :class:`LimitedParameters` - rate limiter and saturation on estimated parameters (IV-D b);
* :class:`SpringEstimator` - clockspring stiffness k_theta_r and offset theta_0 (IV-C1);
* :class:`ModelEstimator` - beta_m = [beta_0, beta_sin, beta_cos, beta_sgn] of eq. (21) (IV-C2);
* :class:`DelayEstimator` - the delay estimates of eqs. (18) and (19);
* :class:`AdaptiveHorizon` - the adaptive prediction horizon tau_pred of eq. (20).

Spring and model estimators have the three modes of IV-D c: ``adapt`` (estimates feed the
controller through the rate limiter and saturation), ``freeze`` (the values in use are held while
the estimates are still computed and reported) and ``offline`` (the offline values are used,
reached through the rate limiter, while the estimates are still reported).

All buffers are allocated once; a least-squares solve runs every ``update_interval`` seconds.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np

from reathm_winch_driver.config import (
    ESTIMATOR_MODES,
    DelayEstimatorConfig,
    ModelEstimatorConfig,
    PredictionConfig,
    SpringEstimatorConfig,
)
from reathm_winch_driver.feedforward import spring_force

__all__ = [
    "saturate_unit",
    "truncated_sign",
    "WindowedLeastSquares",
    "LimitedParameters",
    "SpringEstimator",
    "ModelEstimator",
    "DelayEstimator",
    "AdaptiveHorizon",
]


def saturate_unit(value: float) -> float:
    """sat(x): x inside (-1, 1), sgn(x) outside (J-3 IV-B, below eq. (21))."""
    return 1.0 if value >= 1.0 else (-1.0 if value <= -1.0 else value)


def truncated_sign(value: float, truncation: float) -> float:
    """sgn*(x) of J-3 eq. (20): 0 for |x| < truncation, else +-1."""
    if abs(value) < truncation:
        return 0.0
    return 1.0 if value > 0.0 else -1.0


def _check_mode(mode: str) -> str:
    if mode not in ESTIMATOR_MODES:
        raise ValueError(f"estimator mode must be one of {list(ESTIMATOR_MODES)}, got {mode!r}")
    return mode


class WindowedLeastSquares:
    """J-3 eq. (14) (unweighted) over a ring buffer of the last ``capacity`` samples.

    Column 0 of the model is the intercept and is not stored; ``append`` takes the other
    regressors. The solve centres the regressors first (better conditioned when a regressor
    such as a drum angle carries a large offset) and returns beta = [beta_0, beta_1, ...].
    """

    def __init__(self, regressor_count: int, capacity: int):
        if regressor_count < 1:
            raise ValueError(f"regressor_count must be >= 1, got {regressor_count}")
        if capacity < regressor_count + 2:
            raise ValueError(f"capacity must be >= regressor_count + 2, got {capacity}")
        self._regressors = np.zeros((capacity, regressor_count))
        self._response = np.zeros(capacity)
        self._capacity = capacity
        self._next = 0
        self._count = 0

    @property
    def count(self) -> int:
        """Samples currently in the window."""
        return self._count

    @property
    def regressors(self) -> np.ndarray:
        """The buffered regressor rows (any order), shape (count, l), read-only view."""
        view = self._regressors[: self._count]
        view.flags.writeable = False
        return view

    def append(self, regressors: Sequence[float], response: float) -> None:
        """Add one sample, overwriting the oldest once the window is full."""
        row = self._regressors[self._next]
        for index, value in enumerate(regressors):
            row[index] = value
        self._response[self._next] = response
        self._next = (self._next + 1) % self._capacity
        self._count = min(self._count + 1, self._capacity)

    def solve(self) -> np.ndarray | None:
        """beta minimising sum_k (x_k beta - y_k)^2, or None if rank deficient, too few
        samples or not finite (a huge but finite reading can overflow the solve)."""
        count = self._count
        columns = self._regressors.shape[1]
        if count < columns + 2:
            return None
        # Huge readings may overflow on the way; the result is then rejected as not finite.
        with np.errstate(over="ignore", invalid="ignore"):
            return self._solve(count, columns)

    def _solve(self, count: int, columns: int) -> np.ndarray | None:
        regressors = self._regressors[:count]
        response = self._response[:count]
        means = regressors.mean(axis=0)
        centred = regressors - means
        scale = np.sqrt((centred * centred).mean(axis=0))
        if not np.all(scale > 0.0) or not np.all(np.isfinite(scale)):
            return None
        centred_response = response - response.mean()
        if not np.all(np.isfinite(centred_response)):
            return None                   # overflowed: the SVD would not converge
        slopes, _, rank, singular = np.linalg.lstsq(centred / scale, centred_response,
                                                    rcond=None)
        if rank < columns or singular[-1] < 1e-9 * math.sqrt(count):
            return None
        slopes = slopes / scale
        beta = np.empty(columns + 1)
        beta[0] = response.mean() - float(means @ slopes)
        beta[1:] = slopes
        if not np.all(np.isfinite(beta)):
            return None
        return beta


class LimitedParameters:
    """Parameters in use, moved toward their targets at a bounded rate and kept in bounds
    (J-3 IV-D b: rate limitation and saturation of every estimated parameter)."""

    def __init__(self, initial: Sequence[float], lower: Sequence[float], upper: Sequence[float],
                 rate_limit: Sequence[float]):
        self._lower = np.array(lower, dtype=float)
        self._upper = np.array(upper, dtype=float)
        self._rate = np.array(rate_limit, dtype=float)
        if not (self._lower.shape == self._upper.shape == self._rate.shape):
            raise ValueError("lower, upper and rate_limit must have the same length")
        if np.any(self._lower >= self._upper) or np.any(self._rate <= 0.0):
            raise ValueError("need lower < upper and rate_limit > 0")
        self._value = np.clip(np.array(initial, dtype=float), self._lower, self._upper)
        self._target = self._value.copy()

    @property
    def value(self) -> np.ndarray:
        """The values in use (a copy)."""
        return self._value.copy()

    def item(self, index: int) -> float:
        return float(self._value[index])

    def set_target(self, target: Sequence[float]) -> None:
        """New target, saturated to [lower, upper]; a non-finite target is ignored (the
        values in use stay bounded and finite whatever the estimate)."""
        target = np.asarray(target, dtype=float)
        if not np.all(np.isfinite(target)):
            return
        np.clip(target, self._lower, self._upper, out=self._target)

    def step(self, elapsed: float) -> None:
        """Move the values toward the target by at most rate_limit * elapsed."""
        if elapsed <= 0.0:
            return
        limit = self._rate * elapsed
        self._value += np.clip(self._target - self._value, -limit, limit)


class _Sampler:
    """Decides when a buffered estimator samples (every ``interval``) and solves."""

    def __init__(self, sample_interval: float, update_interval: float):
        self.sample_interval = sample_interval
        self.update_interval = update_interval
        self.next_sample = -math.inf
        self.next_update = -math.inf

    def sample_due(self, time: float) -> bool:
        if time + 1e-9 < self.next_sample:
            return False
        # Stay on the t_0 grid unless we fell behind by a whole interval.
        following = self.next_sample + self.sample_interval
        self.next_sample = following if following > time + 1e-9 else time + self.sample_interval
        return True

    def update_due(self, time: float) -> bool:
        if time + 1e-9 < self.next_update:
            return False
        self.next_update = time + self.update_interval
        return True


class _ModedEstimator(ABC):
    """What the spring and model estimators share: a window solved on the ``_Sampler``'s
    schedule, the mode of J-3 IV-D c and the rate-limited parameters in use (``_limited``,
    set by the subclass, which also defines ``_estimate`` and ``_retarget``)."""

    _limited: LimitedParameters

    def __init__(self, config: SpringEstimatorConfig | ModelEstimatorConfig,
                 regressor_count: int):
        self.config = config
        self._mode = _check_mode(config.mode)
        self._window = WindowedLeastSquares(regressor_count, config.buffer_size)
        self._sampler = _Sampler(config.sample_interval, config.update_interval)
        self.status = "collecting"
        self._last_time = math.nan

    @property
    def mode(self) -> str:
        return self._mode

    def set_mode(self, mode: str) -> None:
        """Switch between ``adapt``, ``freeze`` and ``offline`` (J-3 IV-D c)."""
        self._mode = _check_mode(mode)
        self._retarget()

    @abstractmethod
    def _estimate(self) -> None:
        """Solve the window and set the targets of the rate-limited parameters."""

    @abstractmethod
    def _retarget(self) -> None:
        """Set the targets of the rate-limited parameters for the mode now in force."""

    def _advance(self, time: float) -> None:
        """Solve when an update is due, then move the values in use (held in ``freeze``)."""
        if self._sampler.update_due(time):
            self._estimate()
        if self._mode != "freeze" and math.isfinite(self._last_time):
            self._limited.step(time - self._last_time)
        self._last_time = time

    def _collecting(self) -> bool:
        """Whether the window still holds fewer than ``min_samples`` (the status says so)."""
        count, needed = self._window.count, self.config.min_samples
        if count < needed:
            self.status = f"collecting ({count}/{needed})"
            return True
        return False


class SpringEstimator(_ModedEstimator):
    """Online clockspring stiffness and offset, J-3 IV-C1.

    Every t_0 = ``sample_interval`` the triple (theta_w, theta_s, f) is buffered (K =
    ``buffer_size`` samples) and eq. (14) is solved with X_k = [1, theta_s - theta_w], y = f:
    k_theta_r = beta_k,theta and theta_0 = -beta_0 / beta_k,theta. An estimate is only formed
    when the deflection in the window varies enough (std >= ``min_deflection_spread``): the
    procedure cannot identify the spring from a constant deflection.
    """

    config: SpringEstimatorConfig

    def __init__(self, config: SpringEstimatorConfig, nominal_stiffness: float,
                 nominal_offset: float):
        super().__init__(config, 1)
        self.offline = (float(nominal_stiffness), float(nominal_offset))
        self._limited = LimitedParameters(
            self.offline,
            (config.stiffness_bounds[0], config.offset_bounds[0]),
            (config.stiffness_bounds[1], config.offset_bounds[1]),
            (config.stiffness_rate_limit, config.offset_rate_limit))
        self.estimated_stiffness = math.nan
        self.estimated_offset = math.nan

    @property
    def stiffness(self) -> float:
        """k_theta_r in use, N/rad."""
        return self._limited.item(0)

    @property
    def offset(self) -> float:
        """theta_0 in use, rad."""
        return self._limited.item(1)

    def _retarget(self) -> None:
        if self._mode == "offline":
            self._limited.set_target(self.offline)
        elif self._mode == "freeze":
            self._limited.set_target(self._limited.value)
        elif math.isfinite(self.estimated_stiffness):
            self._limited.set_target((self.estimated_stiffness, self.estimated_offset))

    def observe(self, time: float, drum_angle: float, shaft_angle: float, force: float) -> None:
        """Feed one winch state sample (finite values only)."""
        if self._sampler.sample_due(time):
            self._window.append((shaft_angle - drum_angle,), force)
        self._advance(time)

    def _estimate(self) -> None:
        if self._collecting():
            return
        window = self._window
        spread = float(np.std(window.regressors[:, 0]))
        if spread < self.config.min_deflection_spread:
            self.status = f"deflection spread {spread:.3g} rad too small"
            return
        beta = window.solve()
        if beta is None or not beta[1] > 0.0:
            self.status = "least squares failed"
            return
        self.estimated_stiffness = float(beta[1])
        self.estimated_offset = float(-beta[0] / beta[1])
        self.status = "estimating"
        self._retarget()


class ModelEstimator(_ModedEstimator):
    """Online beta_m of the model-correcting controller (J-3 IV-C2 and IV-D c).

    Buffers, every ``sample_interval``, the force the clockspring model does not explain,
    y = f - k_theta_r (theta_s - theta_w - theta_0) with the spring values in use (the
    collective form of IV-D c with beta_k,theta held at its current estimate), against
    X = [1, sin theta_w, cos theta_w, sat(theta_w_dot / mu), theta_w_dot]. The last column
    takes up the viscous damping c_w,r theta_w_dot, which J-3 lumps into the effective delay
    handled by the predictor (IV-A); only beta_m = [beta_0, beta_sin, beta_cos, beta_sgn] feeds
    eq. (21), so that f ~ f_c - x_m beta_m + (f_2 - c_s,r sgn) and c_s,r = -beta_sgn.
    """

    config: ModelEstimatorConfig

    def __init__(self, config: ModelEstimatorConfig, velocity_saturation: float):
        super().__init__(config, 4)
        self.velocity_saturation = float(velocity_saturation)
        bound = config.coefficient_bound
        self._limited = LimitedParameters(config.offline_coefficients if self._mode == "offline"
                                          else (0.0, 0.0, 0.0, 0.0),
                                          (-bound,) * 4, (bound,) * 4,
                                          (config.coefficient_rate_limit,) * 4)
        self.estimated_coefficients: tuple[float, ...] = (math.nan,) * 4
        self.estimated_viscous_damping = math.nan     # c_w,r = -beta_theta_dot, N s/rad
        self._retarget()

    @property
    def coefficients(self) -> tuple[float, float, float, float]:
        """beta_m in use, N."""
        value = self._limited
        return (value.item(0), value.item(1), value.item(2), value.item(3))

    def model_force(self, drum_angle: float, drum_velocity: float) -> float:
        """x_m beta_m with the coefficients in use, N."""
        limited = self._limited
        return (limited.item(0) + limited.item(1) * math.sin(drum_angle)
                + limited.item(2) * math.cos(drum_angle)
                + limited.item(3) * saturate_unit(drum_velocity / self.velocity_saturation))

    def _retarget(self) -> None:
        if self._mode == "offline":
            self._limited.set_target(self.config.offline_coefficients)
        elif self._mode == "freeze":
            self._limited.set_target(self._limited.value)
        elif math.isfinite(self.estimated_coefficients[0]):
            self._limited.set_target(self.estimated_coefficients)

    def observe(self, time: float, drum_angle: float, drum_velocity: float, shaft_angle: float,
                force: float, spring_stiffness: float, spring_offset: float) -> None:
        """Feed one winch state sample with the spring values in use (finite values only)."""
        if self._sampler.sample_due(time):
            residual = force - spring_force(shaft_angle, drum_angle, spring_stiffness,
                                            spring_offset)
            self._window.append((math.sin(drum_angle), math.cos(drum_angle),
                                 saturate_unit(drum_velocity / self.velocity_saturation),
                                 drum_velocity), residual)
        self._advance(time)

    def _estimate(self) -> None:
        if self._collecting():
            return
        window = self._window
        moving = float(np.mean(np.abs(window.regressors[:, 2]) >= 1.0))
        if moving < self.config.min_moving_fraction:
            self.status = f"moving fraction {moving:.2f} too small"
            return
        beta = window.solve()
        if beta is None:
            self.status = "least squares failed"
            return
        self.estimated_coefficients = (float(beta[0]), float(beta[1]), float(beta[2]),
                                       float(beta[3]))
        self.estimated_viscous_damping = float(-beta[4])
        self.status = "estimating"
        self._retarget()


class DelayEstimator:
    """Windowed delay estimates of J-3 eqs. (18) and (19).

    Eq. (18): for a lagging signal theta_2(t) ~ theta_1(t - tau), eq. (14) with
    X = [1, theta_1, theta_1_dot], y = theta_2 gives tau = -beta_theta_dot / beta_theta. Applied
    to (theta_w -> theta_s) it gives tau_ws and to (theta_c -> theta_s) tau_cs.

    Eq. (19): X = [1, theta_w_dot], y = f~ (with the modelled, not yet compensated
    c_s,r sgn(theta_w_dot) removed by the caller) gives tau_ws = -beta_theta_w_dot / k_theta_r:
    under (17) or (21) the residual delay tau_ws - tau_pred.
    """

    def __init__(self, config: DelayEstimatorConfig):
        self.config = config
        size = config.buffer_size
        self._drum_to_shaft = WindowedLeastSquares(2, size)
        self._command_to_shaft = WindowedLeastSquares(2, size)
        self._force_error = WindowedLeastSquares(1, size)
        self._sampler = _Sampler(config.sample_interval, config.update_interval)
        self._speed_squares = np.zeros(size)
        self._speed_next = 0
        self._speed_count = 0
        self.drum_to_shaft_delay = math.nan          # tau_ws by (18), s
        self.command_to_shaft_delay = math.nan       # tau_cs by (18), s
        self.force_error_delay = math.nan            # tau_ws by (19) (residual, predicted), s
        self.status = "collecting"

    def observe(self, time: float, drum_angle: float, drum_velocity: float, shaft_angle: float,
                shaft_command: float, shaft_command_rate: float, force_error: float,
                spring_stiffness: float) -> None:
        """Feed one sample; command and force error arguments may be NaN (then skipped)."""
        if self._sampler.sample_due(time):
            self._drum_to_shaft.append((drum_angle, drum_velocity), shaft_angle)
            if math.isfinite(shaft_command) and math.isfinite(shaft_command_rate):
                self._command_to_shaft.append((shaft_command, shaft_command_rate), shaft_angle)
            if math.isfinite(force_error):
                self._force_error.append((drum_velocity,), force_error)
            self._speed_squares[self._speed_next] = drum_velocity * drum_velocity
            self._speed_next = (self._speed_next + 1) % self._speed_squares.size
            self._speed_count = min(self._speed_count + 1, self._speed_squares.size)
        if self._sampler.update_due(time):
            self._estimate(spring_stiffness)

    @staticmethod
    def _delay(window: WindowedLeastSquares, minimum: int) -> float:
        if window.count < minimum:
            return math.nan
        beta = window.solve()
        if beta is None or not abs(beta[1]) > 0.0:
            return math.nan
        return float(-beta[2] / beta[1])

    def _estimate(self, spring_stiffness: float) -> None:
        minimum = self.config.min_samples
        if self._speed_count < minimum:
            self.status = f"collecting ({self._speed_count}/{minimum})"
            return
        rms_speed = math.sqrt(float(self._speed_squares[: self._speed_count].mean()))
        if rms_speed < self.config.min_speed:
            self.status = f"rms drum speed {rms_speed:.3g} rad/s too small"
            return
        self.drum_to_shaft_delay = self._delay(self._drum_to_shaft, minimum)
        self.command_to_shaft_delay = self._delay(self._command_to_shaft, minimum)
        if self._force_error.count >= minimum:
            beta = self._force_error.solve()
            self.force_error_delay = (math.nan if beta is None
                                      else float(-beta[1] / spring_stiffness))
        self.status = "estimating"


class AdaptiveHorizon:
    """The adaptive prediction horizon of J-3 IV-A2.

    1. tau_pred,0_dot = -k_tau f~ sgn*(theta_w_dot)                                    (20)
    2. tau_pred,0 saturated to [0, tau_max];
    3. tau_pred = LPF(tau_pred,0), a first-order low-pass of time constant
       ``horizon_filter_time_constant``, additionally rate limited and saturated.
    With ``enabled`` (initially ``adaptive``) false the horizon stays where it is.
    """

    def __init__(self, config: PredictionConfig):
        self.config = config
        self.enabled = config.adaptive     # eq. (20) running (switchable at run time)
        self.raw = config.horizon          # tau_pred,0
        self.value = config.horizon        # tau_pred

    def update(self, elapsed: float, force_error: float, drum_velocity: float) -> float:
        """Advance the adaptation by ``elapsed`` seconds; returns tau_pred."""
        config = self.config
        if not self.enabled or not elapsed > 0.0:
            return self.value
        sign = truncated_sign(drum_velocity, config.velocity_truncation)
        raw = self.raw - config.adaptation_gain * force_error * sign * elapsed
        self.raw = min(max(raw, 0.0), config.horizon_max)
        alpha = elapsed / (config.horizon_filter_time_constant + elapsed)
        change = alpha * (self.raw - self.value)
        limit = config.horizon_rate_limit * elapsed
        change = min(max(change, -limit), limit)
        self.value = min(max(self.value + change, 0.0), config.horizon_max)
        return self.value
