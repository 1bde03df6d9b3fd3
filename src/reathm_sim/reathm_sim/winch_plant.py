"""One cabled winch actuator with a clockspring: the true plant of J-3 eqs. (1)-(5).

Components (J-3 section II-A, angles positive winding the cable onto the drum):

1. Servomotor, eq. (1) with h(s) = 1: a pure delay, theta_s(t) = theta_c(t - tau_cs). Until
   the first command is due the shaft holds its initial angle.
2. Drum, eq. (2): effective radius r = r_0 + k_r theta_w (the unmodelled delta_f, delta_s = 0).
3. Cable, eq. (3): inextensible and massless (Delta l_c = 0, zeta = 0), so the stretched length
   l_w = l_0 + Delta l_w with Delta l_w = -r_0 theta_w - 0.5 k_r theta_w^2. The drum therefore
   follows the geometry: theta_w solves r_0 theta_w + 0.5 k_r theta_w^2 = l_0 - l_w, and

       theta_w_dot  = -l_w_dot / r,
       theta_w_ddot = -(l_w_ddot + k_r theta_w_dot^2) / r.

4. Clockspring: m_1 = k_theta (theta_s - theta_w - theta_0); k_theta and theta_0 may drift
   linearly in time (material creep / warm-up, J-3 II-A3).
5. Force, eq. (4):
       f = (k_theta (theta_s - theta_w - theta_0) + m_2(theta_w)
            - I_w theta_w_ddot - c_w theta_w_dot - c_s sgn(theta_w_dot)) / r,
   with m_2 = r f_2 and f_2(theta_w) = k_1 sin(theta_w) + k_2 cos(theta_w) (J-3 V-B). In the
   force form of eq. (5) at k_r = 0 this is f = k_theta_r theta_tilde - I_w_r theta_w_ddot
   - c_w_r theta_w_dot - c_s_r sgn(theta_w_dot) + f_2, with (.)_r = (.)/r_0.

   A cable cannot push: f is clipped at 0 (slack). While slack the drum is still taken to
   follow the geometry (the cable length is assumed to stay just taut), a simplification
   that only matters outside the rig's [f_min, f_max] operating range.

The plant is generic in the cable geometry: the caller supplies the cable length and its first
two time derivatives (a CDPR from its platform pose, a 1-DOF rig from its mass position).

Typical use::

    plant = WinchPlant(parameters, cable_length=4.42)
    plant.hold(plant.static_shaft_angle(10.0))        # pretension the initial condition
    plant.command(time, shaft_angle)                  # theta_c as it reaches the drive
    force = plant.step(time, length, length_rate, length_acceleration)

``step`` commits the state at ``time``; ``force_at`` evaluates the same model without
committing (for the stages of a Runge-Kutta step).
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import NamedTuple

__all__ = ["WinchPlantParameters", "WinchPlantErrors", "WinchPlant", "WinchOutput"]

#: A command stamped t_c is due at t_c + tau_cs; this tolerance (s) absorbs float round-off.
_TIME_TOLERANCE = 1e-9


def _finite(name: str, value: float, minimum: float | None = None, strict: bool = False
            ) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if minimum is not None and (value <= minimum if strict else value < minimum):
        relation = ">" if strict else ">="
        raise ValueError(f"{name} must be {relation} {minimum}, got {value}")
    return value


@dataclass(frozen=True)
class WinchPlantParameters:
    """True physical parameters of one actuator, in the units of J-3 eq. (4).

    Attributes:
        drum_radius: r_0, m (> 0).
        drum_radius_growth: k_r, m/rad (eq. 2).
        clockspring_stiffness: k_theta, N m/rad (> 0) -- a moment stiffness; the rig's
            ``spring_stiffness`` is k_theta_r = k_theta / r_0 in N/rad.
        spring_offset: theta_0, rad.
        servo_delay: tau_cs, s (>= 0).
        drum_inertia: I_w, kg m^2 (>= 0), drum + clockspring + cable layers.
        viscous_damping: c_w, N m s/rad (>= 0).
        coulomb_damping: c_s, N m (>= 0).
        angle_force: (k_1, k_2), N: f_2(theta_w) = k_1 sin(theta_w) + k_2 cos(theta_w).
        clockspring_stiffness_rate: d k_theta / dt, N m/rad per s (linear drift from t = 0).
        spring_offset_rate: d theta_0 / dt, rad/s (linear drift from t = 0).
    """

    drum_radius: float
    clockspring_stiffness: float
    servo_delay: float
    drum_radius_growth: float = 0.0
    spring_offset: float = 0.0
    drum_inertia: float = 0.0
    viscous_damping: float = 0.0
    coulomb_damping: float = 0.0
    angle_force: tuple[float, float] = (0.0, 0.0)
    clockspring_stiffness_rate: float = 0.0
    spring_offset_rate: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "drum_radius", _finite("drum_radius", self.drum_radius, 0.0, strict=True))
        set_(self, "clockspring_stiffness",
             _finite("clockspring_stiffness", self.clockspring_stiffness, 0.0, strict=True))
        set_(self, "servo_delay", _finite("servo_delay", self.servo_delay, 0.0))
        set_(self, "drum_radius_growth", _finite("drum_radius_growth", self.drum_radius_growth))
        set_(self, "spring_offset", _finite("spring_offset", self.spring_offset))
        for name in ("drum_inertia", "viscous_damping", "coulomb_damping"):
            set_(self, name, _finite(name, getattr(self, name), 0.0))
        angle_force = tuple(self.angle_force)
        if len(angle_force) != 2:
            raise ValueError(f"angle_force must be (k_1, k_2), got {self.angle_force!r}")
        set_(self, "angle_force", tuple(_finite("angle_force", value) for value in angle_force))
        set_(self, "clockspring_stiffness_rate",
             _finite("clockspring_stiffness_rate", self.clockspring_stiffness_rate))
        set_(self, "spring_offset_rate", _finite("spring_offset_rate", self.spring_offset_rate))

    @property
    def spring_stiffness_r(self) -> float:
        """k_theta_r = k_theta / r_0 at t = 0, N/rad (the rig's ``spring_stiffness``)."""
        return self.clockspring_stiffness / self.drum_radius


@dataclass(frozen=True)
class WinchPlantErrors:
    """How the true plant departs from the nominal rig values (the sim's ``sim.winch.*``).

    The true parameters are built by :meth:`apply` from the rig's nominal r_0, k_r,
    k_theta_r, theta_0:

        r_0 = drum_radius_scale * r_0_nominal,     k_r = k_r_nominal + drum_radius_growth_error,
        k_theta = spring_stiffness_scale * k_theta_r_nominal * r_0_nominal,
        theta_0 = theta_0_nominal + spring_offset_error,
        d k_theta / dt = spring_stiffness_rate * r_0_nominal   (rate given in N/rad per s),

    and the unmodelled terms (delay, inertia, damping, f_2) are taken as they are.
    """

    servo_delay: float = 0.015
    drum_inertia: float = 0.0
    viscous_damping: float = 0.0
    coulomb_damping: float = 0.0
    angle_force: tuple[float, float] = (0.0, 0.0)
    spring_stiffness_scale: float = 1.0
    spring_offset_error: float = 0.0
    spring_stiffness_rate: float = 0.0      # N/rad per s, in k_theta_r units
    spring_offset_rate: float = 0.0         # rad/s
    drum_radius_scale: float = 1.0
    drum_radius_growth_error: float = 0.0   # m/rad

    def apply(self, drum_radius: float, drum_radius_growth: float, spring_stiffness: float,
              spring_offset: float) -> WinchPlantParameters:
        """True parameters from the nominal r_0 [m], k_r [m/rad], k_theta_r [N/rad], theta_0."""
        if not math.isfinite(self.spring_stiffness_scale) or self.spring_stiffness_scale <= 0:
            raise ValueError(
                f"spring_stiffness_scale must be > 0, got {self.spring_stiffness_scale}")
        if not math.isfinite(self.drum_radius_scale) or self.drum_radius_scale <= 0:
            raise ValueError(f"drum_radius_scale must be > 0, got {self.drum_radius_scale}")
        return WinchPlantParameters(
            drum_radius=self.drum_radius_scale * drum_radius,
            drum_radius_growth=drum_radius_growth + self.drum_radius_growth_error,
            clockspring_stiffness=self.spring_stiffness_scale * spring_stiffness * drum_radius,
            spring_offset=spring_offset + self.spring_offset_error,
            servo_delay=self.servo_delay,
            drum_inertia=self.drum_inertia,
            viscous_damping=self.viscous_damping,
            coulomb_damping=self.coulomb_damping,
            angle_force=tuple(self.angle_force),
            clockspring_stiffness_rate=self.spring_stiffness_rate * drum_radius,
            spring_offset_rate=self.spring_offset_rate,
        )


class WinchOutput(NamedTuple):
    """The plant evaluated at one instant (see :meth:`WinchPlant.force_at`). A named tuple:
    one is made per plant and 1 ms step, and a frozen dataclass took five times as long to
    build (a twentieth of the simulator's step)."""

    force: float            # f, N (>= 0)
    shaft_angle: float      # theta_s, rad
    drum_angle: float       # theta_w, rad
    drum_velocity: float    # theta_w_dot, rad/s
    drum_acceleration: float  # theta_w_ddot, rad/s^2
    effective_radius: float   # r, m
    slack: bool             # the model force was negative and clipped to 0


class WinchPlant:
    """The J-3 actuator: command in (theta_c), force out, given the cable length trajectory.

    Args:
        parameters: the true plant parameters.
        cable_length: l_w at start, m (> 0).
        drum_angle: theta_w at start, rad; defines l_0 so that eq. (3) holds at the start.
        shaft_angle: theta_s held at start, rad; None holds the zero-deflection angle
            theta_w + theta_0 (zero spring moment).
        time: the start time, s.

    Drift laws: every force evaluation reads k_theta(t) from :meth:`clockspring_stiffness`
    and theta_0(t) from ``_spring_offset``; a subclass may override these two to model
    another drift than the linear one of the parameters.
    """

    def __init__(self, parameters: WinchPlantParameters, cable_length: float,
                 drum_angle: float = 0.0, shaft_angle: float | None = None, time: float = 0.0):
        self.parameters = parameters
        cable_length = _finite("cable_length", cable_length, 0.0, strict=True)
        drum_angle = _finite("drum_angle", drum_angle)
        self._time = _finite("time", time)
        r_0, k_r = parameters.drum_radius, parameters.drum_radius_growth
        if r_0 + k_r * drum_angle <= 0.0:
            raise ValueError(f"drum_angle {drum_angle} gives a non-positive effective radius")
        # l_w = l_0 - r_0 theta_w - 0.5 k_r theta_w^2  (eq. 3) at the start.
        self._unwound_zero_length = cable_length + r_0 * drum_angle + 0.5 * k_r * drum_angle ** 2
        self._held_shaft_angle = (drum_angle + self._spring_offset(self._time)
                                  if shaft_angle is None else _finite("shaft_angle", shaft_angle))
        self._command_times: list[float] = []
        self._command_angles: list[float] = []
        self._last_command_time = -math.inf
        self._state = self.force_at(self._time, cable_length, 0.0, 0.0)

    # ------------------------------------------------------------------ parameters in time
    def _spring_offset(self, time: float) -> float:
        p = self.parameters
        return p.spring_offset + p.spring_offset_rate * time

    def clockspring_stiffness(self, time: float) -> float:
        """True k_theta(t), N m/rad (linear drift from t = 0)."""
        p = self.parameters
        return p.clockspring_stiffness + p.clockspring_stiffness_rate * time

    def spring_offset(self, time: float) -> float:
        """True theta_0(t), rad (linear drift from t = 0)."""
        return self._spring_offset(time)

    # ------------------------------------------------------------------ geometry (eq. 3)
    def drum_angle_for_length(self, cable_length: float) -> tuple[float, float]:
        """(theta_w, r) that give ``cable_length`` by eq. (3) with an inextensible cable.

        Solves r_0 theta + 0.5 k_r theta^2 = l_0 - l, the root continuous with k_r -> 0:
        theta = 2 s / (r_0 + sqrt(r_0^2 + 2 k_r s)), s = l_0 - l; r = sqrt(r_0^2 + 2 k_r s).
        """
        r_0, k_r = self.parameters.drum_radius, self.parameters.drum_radius_growth
        wound = self._unwound_zero_length - cable_length
        discriminant = r_0 * r_0 + 2.0 * k_r * wound
        if discriminant <= 0.0:
            raise ValueError(f"cable length {cable_length} m is beyond the drum: the effective "
                             f"radius r_0 + k_r theta_w would be <= 0")
        radius = math.sqrt(discriminant)
        return 2.0 * wound / (r_0 + radius), radius

    # ------------------------------------------------------------------ servo (eq. 1)
    def shaft_angle_at(self, time: float) -> float:
        """theta_s(t) = theta_c(t - tau_cs): the latest command issued at or before t - tau_cs,
        else the held initial angle."""
        due = time - self.parameters.servo_delay
        index = bisect.bisect_right(self._command_times, due + _TIME_TOLERANCE) - 1
        return self._held_shaft_angle if index < 0 else self._command_angles[index]

    def shaft_changes_between(self, start: float, end: float) -> list[float]:
        """The instants strictly inside (``start``, ``end``) at which theta_s jumps: the
        times the pending commands reach the shaft, t_c + tau_cs (J-3 eq. (1)), that lie
        more than the time tolerance inside. theta_s is constant between two of them."""
        delay = self.parameters.servo_delay
        first = bisect.bisect_right(self._command_times, start - delay + _TIME_TOLERANCE)
        last = bisect.bisect_left(self._command_times, end - delay - _TIME_TOLERANCE)
        return [time + delay for time in self._command_times[first:last]]

    def command(self, time: float, shaft_angle: float) -> None:
        """Receive theta_c at ``time`` (s); it reaches the shaft at time + tau_cs.

        Raises ValueError for non-finite input or a time earlier than the previous command
        (a command at the same time replaces the previous one).
        """
        time = _finite("command time", time)
        shaft_angle = _finite("shaft_angle", shaft_angle)
        if time < self._last_command_time:
            raise ValueError(f"command time {time} s precedes the previous command "
                             f"({self._last_command_time} s)")
        if self._command_times and time == self._command_times[-1]:
            self._command_angles[-1] = shaft_angle
        else:
            self._command_times.append(time)
            self._command_angles.append(shaft_angle)
        self._last_command_time = time

    def hold(self, shaft_angle: float) -> None:
        """Hold the shaft at ``shaft_angle`` now (drive initial position): pending commands
        are discarded and the angle applies immediately, without the servo delay."""
        self._held_shaft_angle = _finite("shaft_angle", shaft_angle)
        self._command_times.clear()
        self._command_angles.clear()
        state = self._state
        self._state = self.force_at(self._time, self._cable_length_now(),
                                    -state.drum_velocity * state.effective_radius, 0.0)

    def _cable_length_now(self) -> float:
        p = self.parameters
        theta = self._state.drum_angle
        return (self._unwound_zero_length - p.drum_radius * theta
                - 0.5 * p.drum_radius_growth * theta ** 2)

    def static_shaft_angle(self, force: float, cable_length: float | None = None,
                           time: float | None = None) -> float:
        """The shaft angle that gives ``force`` (N) at rest at ``cable_length`` (default: the
        current one) and ``time`` (default: now): eq. (4) with theta_w_dot = theta_w_ddot = 0,
        theta_s = theta_w + theta_0 + r (f - f_2(theta_w)) / k_theta."""
        force = _finite("force", force, 0.0)
        time = self._time if time is None else _finite("time", time)
        length = self._cable_length_now() if cable_length is None else cable_length
        theta_w, radius = self.drum_angle_for_length(length)
        k_1, k_2 = self.parameters.angle_force
        angle_force = k_1 * math.sin(theta_w) + k_2 * math.cos(theta_w)
        return (theta_w + self._spring_offset(time)
                + radius * (force - angle_force) / self.clockspring_stiffness(time))

    # ------------------------------------------------------------------ force (eqs. 4-5)
    def _evaluate(self, time: float, cable_length: float, cable_length_rate: float,
                  cable_length_acceleration: float, shaft_angle: float | None = None
                  ) -> tuple[float, ...]:
        """Eq. (4): (unclipped force, theta_s, theta_w, theta_w_dot, theta_w_ddot, r), with
        theta_s = ``shaft_angle`` if given, else :meth:`shaft_angle_at` ``time``."""
        p = self.parameters
        theta_w, radius = self.drum_angle_for_length(cable_length)
        drum_velocity = -cable_length_rate / radius
        drum_acceleration = -(cable_length_acceleration
                              + p.drum_radius_growth * drum_velocity * drum_velocity) / radius
        theta_s = self.shaft_angle_at(time) if shaft_angle is None else shaft_angle
        deflection = theta_s - theta_w - self._spring_offset(time)
        stiffness = self.clockspring_stiffness(time)
        k_1, k_2 = p.angle_force
        moment = stiffness * deflection - p.drum_inertia * drum_acceleration \
            - p.viscous_damping * drum_velocity
        if k_1 or k_2:
            moment += radius * (k_1 * math.sin(theta_w) + k_2 * math.cos(theta_w))
        if drum_velocity != 0.0:
            moment -= math.copysign(p.coulomb_damping, drum_velocity)
        return moment / radius, theta_s, theta_w, drum_velocity, drum_acceleration, radius

    def force_value(self, time: float, cable_length: float, cable_length_rate: float,
                    cable_length_acceleration: float, shaft_angle: float | None = None
                    ) -> float:
        """The cable force f >= 0 (N) of eq. (4) at ``time``, without committing (hot path);
        ``shaft_angle``, if given, is theta_s (the one in force over an integration step
        that no shaft change splits, :meth:`shaft_changes_between`)."""
        force = self._evaluate(time, cable_length, cable_length_rate,
                               cable_length_acceleration, shaft_angle)[0]
        return force if force > 0.0 else 0.0

    def force_at(self, time: float, cable_length: float, cable_length_rate: float,
                 cable_length_acceleration: float) -> WinchOutput:
        """Evaluate eq. (4) at ``time`` for the given cable kinematics, without committing.

        cable_length: l_w (m); cable_length_rate: dl_w/dt (m/s, positive paying out);
        cable_length_acceleration: d^2 l_w/dt^2 (m/s^2).
        """
        force, theta_s, theta_w, drum_velocity, drum_acceleration, radius = self._evaluate(
            time, cable_length, cable_length_rate, cable_length_acceleration)
        slack = force < 0.0
        return WinchOutput(force=0.0 if slack else force, shaft_angle=theta_s,
                           drum_angle=theta_w, drum_velocity=drum_velocity,
                           drum_acceleration=drum_acceleration, effective_radius=radius,
                           slack=slack)

    def step(self, time: float, cable_length: float, cable_length_rate: float,
             cable_length_acceleration: float) -> float:
        """Commit the plant state at ``time`` (s, non-decreasing) and return the force f (N).

        Arguments as :meth:`force_at`.
        """
        time = _finite("time", time)
        if time < self._time:
            raise ValueError(f"time {time} s precedes the plant time {self._time} s")
        for name, value in (("cable_length", cable_length),
                            ("cable_length_rate", cable_length_rate),
                            ("cable_length_acceleration", cable_length_acceleration)):
            _finite(name, value)
        self._state = self.force_at(time, cable_length, cable_length_rate,
                                    cable_length_acceleration)
        self._time = time
        self._prune(time)
        return self._state.force

    def _prune(self, time: float) -> None:
        """Forget commands superseded before time - tau_cs (keep the one in force)."""
        index = bisect.bisect_right(self._command_times, time - self.parameters.servo_delay
                                    + _TIME_TOLERANCE) - 1
        if index > 0:
            del self._command_times[:index]
            del self._command_angles[:index]

    # ------------------------------------------------------------------ committed state
    @property
    def time(self) -> float:
        return self._time

    @property
    def output(self) -> WinchOutput:
        """Everything evaluated at the last committed time."""
        return self._state

    @property
    def force(self) -> float:
        """True cable force f, N (>= 0)."""
        return self._state.force

    @property
    def shaft_angle(self) -> float:
        """theta_s, rad."""
        return self._state.shaft_angle

    @property
    def drum_angle(self) -> float:
        """theta_w, rad."""
        return self._state.drum_angle

    @property
    def drum_velocity(self) -> float:
        """theta_w_dot, rad/s."""
        return self._state.drum_velocity

    @property
    def effective_radius(self) -> float:
        """r = r_0 + k_r theta_w, m."""
        return self._state.effective_radius

    @property
    def slack(self) -> bool:
        return self._state.slack
