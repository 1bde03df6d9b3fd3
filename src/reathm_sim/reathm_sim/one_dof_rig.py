"""The 1-DOF actuated mass-spring rig of J-3 Fig. 9 (section II-D), simulated.

A mass hangs from the roof suspension point on linear springs; the cables of the actuators
pull it down along the same vertical axis. Every actuator is the full J-3 winch of
:class:`reathm_sim.winch_plant.WinchPlant` (servo pure delay, r = r_0 + k_r theta_w,
clockspring k_theta and theta_0 with drift, drum inertia, viscous and Coulomb damping,
f_2 = k_1 sin theta_w + k_2 cos theta_w, slack); actuator 1 carries the load cell of eq. 2.8.

* Configuration 1 (Fig. 9b): the end effector of actuator 1 is fixed to the roof suspension
  point: constant cable length, the drum does not move.
* Configuration 2 (Fig. 9c): actuator 1 (force control) and actuator 2 (tracking a prescribed
  shaft angle theta_c2) both act on the mass z (up positive, 0 at the initial equilibrium):

      (m + sum_i I_w,i / r_i^2) z_ddot = F_pre - k_s z - c_m z_dot - sum_i f_i(z, z_dot, t)

  where f_i is the cable force of eq. (4) without its inertia term (the drum inertia is moved to
  the left: theta_w_ddot = -l_ddot / r with l_ddot = z_ddot), F_pre the suspension preload that
  makes z = 0 an equilibrium at the initial cable forces. Both cables run vertically from the
  floor to the mass, so l_i = l_i0 + z. Integrated by classic Runge-Kutta (RK4) with the
  shaft angles piecewise constant between command instants.

Drift of the clockspring (J-3 II-A3, Test 1) is scheduled with :class:`SpringDrift`: a linear
ramp of k_theta_r and theta_0 between two times (on top of the plant's own linear drift).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from reathm_common.params import ParameterError, get_float, get_int, get_positive_float
from reathm_common.rig import Rig, check_force_in_bounds

from reathm_sim.config import winch_errors_from_params
from reathm_sim.sensors import Encoder, LoadCell, LoadCellParameters
from reathm_sim.winch_plant import WinchPlant, WinchPlantErrors, WinchPlantParameters

__all__ = ["SpringDrift", "OneDofRigParameters", "RigSample", "OneDofRig",
           "one_dof_rig_parameters_from_params"]

GRAVITY = 9.81


@dataclass(frozen=True)
class SpringDrift:
    """Ramp of the clockspring characteristics between ``start`` and ``end`` (s).

    k_theta_r changes by ``stiffness_change`` (N/rad) and theta_0 by ``offset_change`` (rad),
    linearly in time, then stay (J-3 Fig. 12: the spring alters after about 300 s).
    """

    start: float = 0.0
    end: float = 0.0
    stiffness_change: float = 0.0
    offset_change: float = 0.0

    def __post_init__(self) -> None:
        for name in ("start", "end", "stiffness_change", "offset_change"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"drift {name} must be finite")
        if self.end < self.start:
            raise ValueError(f"drift end {self.end} s precedes its start {self.start} s")

    def fraction(self, time: float) -> float:
        if time <= self.start:
            return 0.0
        if time >= self.end:
            return 1.0
        return (time - self.start) / (self.end - self.start)


class _DriftingWinchPlant(WinchPlant):
    """WinchPlant with a :class:`SpringDrift` ramp on k_theta and theta_0.

    WinchPlant models drift as a linear rate from t = 0 only; this adds the ramp by overriding
    the two time functions the plant's force model reads.
    """

    def __init__(self, parameters: WinchPlantParameters, drift: SpringDrift, **kwargs: Any):
        self._drift = drift
        super().__init__(parameters, **kwargs)

    def clockspring_stiffness(self, time: float) -> float:
        base = super().clockspring_stiffness(time)
        return base + (self._drift.stiffness_change * self.parameters.drum_radius
                       * self._drift.fraction(time))

    def _spring_offset(self, time: float) -> float:
        return (super()._spring_offset(time)
                + self._drift.offset_change * self._drift.fraction(time))

    def true_spring_stiffness_r(self, time: float) -> float:
        """k_theta_r(t) = k_theta(t) / r_0, N/rad."""
        return self.clockspring_stiffness(time) / self.parameters.drum_radius


@dataclass(frozen=True)
class OneDofRigParameters:
    """Physical description of the rig (keys ``one_dof_rig.*``, see the rig file)."""

    configuration: int = 2                        # 1: fixed end effector, 2: moving
    mass: float = 0.5                             # m, kg
    suspension_stiffness: float = 133.0           # k_s, N/m
    mass_damping: float = 1.0                     # c_m, N s/m
    cable_length: float = 1.5                     # l_0 of both cables at z = 0, m
    initial_force: float = 8.0                    # f_1 at start, N
    actuator_2_force: float = 8.0                 # f_2 at start (and at theta_c2 = Delta_0), N
    substeps: int = 2                             # RK4 steps per control period
    actuator_1: WinchPlantErrors = field(default_factory=WinchPlantErrors)
    actuator_2: WinchPlantErrors = field(default_factory=WinchPlantErrors)
    drift: SpringDrift = field(default_factory=SpringDrift)
    load_cell: LoadCellParameters = field(default_factory=LoadCellParameters)
    encoder_counts: int = 0

    def __post_init__(self) -> None:
        if self.configuration not in (1, 2):
            raise ValueError(f"configuration must be 1 or 2, got {self.configuration}")
        for name in ("mass", "cable_length", "initial_force", "actuator_2_force"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be > 0, got {value}")
        for name in ("suspension_stiffness", "mass_damping"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be >= 0, got {value}")
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps}")


@dataclass(frozen=True, slots=True)
class RigSample:
    """What the control system of actuator 1 samples at one instant, plus the truth."""

    time: float
    drum_angle: float          # theta_w, rad (encoder)
    shaft_angle: float         # theta_s, rad (encoder)
    measured_force: float      # f_m, N (load cell, eq. 2.8)
    true_force: float          # f, N
    drum_velocity: float       # theta_w_dot, rad/s (truth)
    position: float            # z, m, end effector (mass) position
    actuator_2_force: float    # N


def one_dof_rig_parameters_from_params(params: Mapping[str, Any], prefix: str = "one_dof_rig"
                                       ) -> OneDofRigParameters:
    """Build :class:`OneDofRigParameters` from flat ``<prefix>.*`` keys (errors name the key)."""
    def key(name: str) -> str:
        return f"{prefix}.{name}"

    configuration = get_int(params, key("configuration"), 2)
    if configuration not in (1, 2):
        raise ParameterError(key("configuration"), f"must be 1 or 2, got {configuration}")
    scale_error = get_float(params, key("load_cell.scale_error"), 0.0)
    if scale_error <= -1.0:
        raise ParameterError(key("load_cell.scale_error"), "must be > -1")
    drift_start = get_float(params, key("drift.start"), 0.0, minimum=0.0)
    drift_end = get_float(params, key("drift.end"), drift_start, minimum=drift_start)
    return OneDofRigParameters(
        configuration=configuration,
        mass=get_positive_float(params, key("mass"), 0.5),
        suspension_stiffness=get_float(params, key("suspension_stiffness"), 133.0, minimum=0.0),
        mass_damping=get_float(params, key("mass_damping"), 1.0, minimum=0.0),
        cable_length=get_positive_float(params, key("cable_length"), 1.5),
        initial_force=get_positive_float(params, key("initial_force"), 8.0),
        actuator_2_force=get_positive_float(params, key("actuator_2_force"), 8.0),
        substeps=get_int(params, key("substeps"), 2, minimum=1, maximum=50),
        actuator_1=winch_errors_from_params(params, key("actuator_1")),
        actuator_2=winch_errors_from_params(params, key("actuator_2")),
        drift=SpringDrift(start=drift_start, end=drift_end,
                          stiffness_change=get_float(params, key("drift.stiffness_change"), 0.0),
                          offset_change=get_float(params, key("drift.offset_change"), 0.0)),
        load_cell=LoadCellParameters(
            scale_error=scale_error,
            bias=get_float(params, key("load_cell.bias"), 0.0),
            noise=get_float(params, key("load_cell.noise"), 0.0, minimum=0.0),
            bias_rate=get_float(params, key("load_cell.bias_rate"), 0.0),
        ),
        encoder_counts=get_int(params, key("encoder.counts_per_revolution"), 0, minimum=0),
    )


class OneDofRig:
    """The J-3 1-DOF rig: advance in time, command the actuators, sample actuator 1.

    Args:
        parameters: the physical rig.
        rig: the rig description (nominal drum and spring values of ``winch_names``).
        winch_names: (actuator 1, actuator 2) cable names in ``rig``.
        rng: the random stream of the load cell.

    Raises ParameterError (naming ``one_dof_rig.initial_force`` or ``.actuator_2_force``) when
    an initial cable force lies outside [f_min, f_max] of its cable.
    """

    def __init__(self, parameters: OneDofRigParameters, rig: Rig, rng: np.random.Generator,
                 winch_names: tuple[str, str] | None = None):
        self.parameters = parameters
        names = winch_names or (rig.cable_names[0], rig.cable_names[1] if rig.cable_count > 1
                                else rig.cable_names[0])
        self.winch_names = names
        check_force_in_bounds(rig, "one_dof_rig.initial_force", parameters.initial_force,
                              [names[0]])
        if parameters.configuration == 2:
            check_force_in_bounds(rig, "one_dof_rig.actuator_2_force",
                                  parameters.actuator_2_force, [names[1]])
        plants = []
        for name, errors, drift in ((names[0], parameters.actuator_1, parameters.drift),
                                    (names[1], parameters.actuator_2, SpringDrift())):
            nominal = rig.winch(name)
            true = errors.apply(nominal.drum_radius, nominal.drum_radius_growth,
                                nominal.spring_stiffness, nominal.spring_offset)
            plant = _DriftingWinchPlant(true, drift, cable_length=parameters.cable_length)
            plants.append(plant)
        self.actuator_1, self.actuator_2 = plants
        self.load_cell = LoadCell(parameters.load_cell, rng)
        self.encoder = Encoder(parameters.encoder_counts)
        self._time = 0.0
        self._position = 0.0
        self._velocity = 0.0
        self._acceleration = 0.0
        self.actuator_1.hold(self.actuator_1.static_shaft_angle(parameters.initial_force))
        second_force = parameters.actuator_2_force if parameters.configuration == 2 else 0.0
        if parameters.configuration == 2:
            self.actuator_2.hold(self.actuator_2.static_shaft_angle(second_force))
        # Suspension preload: z = 0 is the equilibrium at the initial forces.
        self._preload = parameters.initial_force + second_force
        self.actuator_2_rest_angle = self.actuator_2.shaft_angle_at(0.0)   # Delta_0 of theta_c2

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        return self._time

    @property
    def position(self) -> float:
        """z, m (up positive, 0 at the initial equilibrium)."""
        return self._position

    @property
    def velocity(self) -> float:
        return self._velocity

    def true_spring_stiffness(self, time: float | None = None) -> float:
        """k_theta_r(t) of actuator 1, N/rad."""
        return self.actuator_1.true_spring_stiffness_r(self._time if time is None else time)

    def true_spring_offset(self, time: float | None = None) -> float:
        """theta_0(t) of actuator 1, rad."""
        return self.actuator_1.spring_offset(self._time if time is None else time)

    # ------------------------------------------------------------------ commands
    def command(self, time: float, shaft_angle: float) -> None:
        """theta_c of actuator 1 reaching its drive at ``time`` (servo delay follows)."""
        self.actuator_1.command(time, shaft_angle)

    def command_actuator_2(self, time: float, shaft_angle: float) -> None:
        """theta_c2 of actuator 2 (configuration 2)."""
        self.actuator_2.command(time, shaft_angle)

    # ------------------------------------------------------------------ dynamics
    def _acceleration_at(self, time: float, position: float,
                         velocity: float) -> tuple[float, float, float]:
        """z_ddot and the two cable forces at a state (inertia terms solved with z_ddot)."""
        length = self.parameters.cable_length + position
        outputs = []
        added_mass = 0.0
        static = 0.0
        for plant in (self.actuator_1, self.actuator_2):
            output = plant.force_at(time, length, velocity, 0.0)
            inertia = plant.parameters.drum_inertia / (output.effective_radius ** 2)
            raw = output.force
            outputs.append((raw, inertia, output.slack))
            if not output.slack:
                added_mass += inertia
                static += raw
        parameters = self.parameters
        acceleration = ((self._preload - parameters.suspension_stiffness * position
                         - parameters.mass_damping * velocity - static)
                        / (parameters.mass + added_mass))
        forces = [0.0 if slack else max(raw + inertia * acceleration, 0.0)
                  for raw, inertia, slack in outputs]
        return acceleration, forces[0], forces[1]

    def advance(self, duration: float) -> None:
        """Integrate the rig over ``duration`` seconds in ``substeps`` RK4 steps."""
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"duration must be > 0, got {duration}")
        steps = self.parameters.substeps
        step = duration / steps
        length0 = self.parameters.cable_length
        for _ in range(steps):
            time = self._time
            end = time + step
            if self.parameters.configuration == 1:
                self.actuator_1.step(end, length0, 0.0, 0.0)
                self._time = end
                continue
            z, v = self._position, self._velocity
            a1, _, _ = self._acceleration_at(time, z, v)
            a2, _, _ = self._acceleration_at(time + 0.5 * step, z + 0.5 * step * v,
                                             v + 0.5 * step * a1)
            a3, _, _ = self._acceleration_at(time + 0.5 * step,
                                             z + 0.5 * step * (v + 0.5 * step * a1),
                                             v + 0.5 * step * a2)
            a4, _, _ = self._acceleration_at(end, z + step * (v + 0.5 * step * a2), v + step * a3)
            self._position = z + step * v + step * step / 6.0 * (a1 + a2 + a3)
            self._velocity = v + step / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            acceleration, _, _ = self._acceleration_at(end, self._position, self._velocity)
            self._acceleration = acceleration
            length = length0 + self._position
            self.actuator_1.step(end, length, self._velocity, acceleration)
            self.actuator_2.step(end, length, self._velocity, acceleration)
            self._time = end

    # ------------------------------------------------------------------ sensors
    def sample(self) -> RigSample:
        """Encoders and load cell of actuator 1 at the current time."""
        output = self.actuator_1.output
        return RigSample(
            time=self._time,
            drum_angle=self.encoder.read(output.drum_angle),
            shaft_angle=self.encoder.read(output.shaft_angle),
            measured_force=self.load_cell.measure(output.force, self._time),
            true_force=output.force,
            drum_velocity=output.drum_velocity,
            position=self._position,
            actuator_2_force=(self.actuator_2.output.force
                              if self.parameters.configuration == 2 else 0.0),
        )
