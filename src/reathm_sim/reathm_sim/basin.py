"""The simulated basin: everything physical in a ReaTHM test of a moored platform.

One :class:`BasinSimulation` holds

- the hybrid platform: the 3-DOF vessel of eq. 2.6 (:mod:`reathm_sim.platform`) loaded only by
  its n cables; cable i pulls with its true force f_i along u_i at the anchor E_i, so the load
  is the wrench of eq. 2.4, w = sum_i f_i [u_i; r_i^a x u_i] (forces in {a}, moments about
  O^b), of which the 3-DOF model takes Fx, Fy and Mz;
- n winch plants (:mod:`reathm_sim.winch_plant`, J-3 eqs. 1-5) at the rig geometry, with true
  parameters = nominal rig values with the configured errors; cable lengths, directions and
  lever arms come from :func:`reathm_allocation.kinematics.cable_vectors`;
- a load cell per cable (eq. 2.8), shaft/drum encoders, and the motion capture
  (rate, noise, delay; :mod:`reathm_sim.sensors`);
- the ideal unpartitioned twin: the same platform model loaded by its own instance of the
  numerical substructure model (:class:`reathm_numerical.substructure.SubstructureModel`),
  exactly and without delay. The difference between the two poses is the error the hybrid
  loop makes.

Time is simulation seconds from 0 on a fixed grid t = k * step (step <= 1 ms). Integration:
RK4 for both platforms; inside a step the winch forces are re-evaluated at every RK4 stage
from the stage pose and velocity (so the delay-induced and damping forces act within the
step), while the cable acceleration needed for the drum-inertia term of J-3 eq. (4) is the
finite difference of the cable length rate over the previous step (an explicit one-step lag;
the drum inertia's equivalent mass I_w / r^2 is a few per cent of the platform's at most).

The twin's model is started when the simulation is built, at the twin's held pose and at rest
(a stateful model's initial-condition solve, MoorDyn's Init, belongs to start-up, never to a
cycle of the loop), and stepped with the held twin until release. It is coupled at every RK4
stage too: each step takes a checkpoint at t_k, evaluates stages 2-4 as trial steps
from it (restore, step to the stage time with the stage pose and d eta / dt) and then
commits one step to t_k + h with the new state, whose load is stage 1 of the next step. For a
model whose load depends only on the time and the pose (C-2 eq. (1) with eq. (13)) this is
RK4 with the load evaluated at every stage; a stateful model is stepped four times per 1 ms
step (stages 2-4 plus the commit), each from the state at t_k. A model too costly for that in
real time (MoorDyn: a checkpoint of its lines is ~0.6 ms) is coupled once per step instead
(``BasinConfig.twin_coupling = "step"``): every stage takes the load of t_k and the model is
stepped once to t_k + h with the new state, an explicit coupling whose lag of one step (1 ms,
a damping error of about -K h / 2: 0.008 N s/m at k_x = 16 N/m) is far below the loop's.

Start: both platforms are held at ``initial_pose`` at rest and each drive holds the shaft angle
that gives ``initial_pretension`` there. :meth:`release` frees both at the same instant.

Actuators (``BasinConfig.actuators``): ``"winches"``, the J-3 plants above, commanded with
theta_c (:meth:`BasinSimulation.command`); or ``"ideal"``, cables whose tensions are the target
forces from the instant each f_c arrives (:meth:`BasinSimulation.apply_target_forces`,
:mod:`reathm_sim.ideal_actuators`): the force delay alone, the case of C-2 eq. (12). The
plants still follow the cable geometry (their drum angles are read), but pull nothing.

Typical use (the simulator node maps sim time to the ROS clock)::

    sim = BasinSimulation(config, rig, substructure_from_params(params))   # the twin's model
    sim.command(cable_index, time, shaft_angle)      # theta_c received at `time`
    sim.advance_to(time)
    sim.pop_pose_samples()                           # [(acquisition_time, pose6)], delayed
    sim.winch_readings()                             # encoders, load cells, true forces
    sim.release()
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from reathm_allocation.kinematics import MINIMUM_CABLE_LENGTH, KinematicsError, cable_vectors
from reathm_common.rig import Rig, check_force_in_bounds
from reathm_numerical.substructure import SubstructureModel, check_wrench
from reathm_sim.ideal_actuators import IdealActuators
from reathm_sim.platform import PlatformModel, PlatformParameters
from reathm_sim.sensors import (
    Encoder,
    LoadCell,
    LoadCellParameters,
    MotionCapture,
    MotionCaptureParameters,
    PoseSample,
)
from reathm_sim.winch_plant import WinchPlant, WinchPlantErrors

__all__ = ["ACTUATORS", "TWIN_COUPLINGS", "BasinConfig", "BasinSimulation", "WinchReading",
           "ModelClock", "MAX_STEP"]

#: Maps simulation time (s) to the time the twin's numerical model is given (s).
ModelClock = Callable[[float], float]

#: The largest internal integration step allowed, s.
MAX_STEP = 0.001

#: The actuators the simulation can have (module docstring).
ACTUATORS = ("winches", "ideal")
#: How the twin's model is coupled: at every RK4 stage, or once per step (module docstring).
TWIN_COUPLINGS = ("stages", "step")

_PLANAR = (0, 1, 5)
_PLANAR_INDEX = np.array(_PLANAR)


@dataclass(frozen=True)
class BasinConfig:
    """Everything the simulator needs besides the rig (see :mod:`reathm_sim.config`).

    Attributes:
        platform: inertia and damping of the platform (eq. 2.6).
        step: internal integration step, s (0 < step <= 1 ms).
        publish_rate: rate at which the node publishes winch states, Hz (node use only).
        seed: seed of every random stream (load cells, motion capture).
        initial_pose: (x [m], y [m], yaw [rad]) at which both platforms are held until release.
        initial_pretension: cable tension the drives hold at start, N; None = rig safe_pretension.
        winch: the true winch plants relative to the rig's nominal values.
        load_cell: eq. 2.8 coefficients, the same for every cable (independent noise).
        mocap: motion-capture rate, delay and noise.
        encoder_counts: counts per revolution of the shaft and drum encoders (0 = ideal).
        actuators: one of :data:`ACTUATORS` (module docstring).
        twin_coupling: one of :data:`TWIN_COUPLINGS` (module docstring).
    """

    platform: PlatformParameters
    step: float = MAX_STEP
    publish_rate: float = 200.0
    seed: int = 0
    initial_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    initial_pretension: float | None = None
    winch: WinchPlantErrors = field(default_factory=WinchPlantErrors)
    load_cell: LoadCellParameters = field(default_factory=LoadCellParameters)
    mocap: MotionCaptureParameters = field(default_factory=MotionCaptureParameters)
    encoder_counts: int = 0
    actuators: str = "winches"
    twin_coupling: str = "stages"

    def __post_init__(self) -> None:
        if self.actuators not in ACTUATORS:
            raise ValueError(f"actuators must be one of {ACTUATORS}, got {self.actuators!r}")
        if self.twin_coupling not in TWIN_COUPLINGS:
            raise ValueError(f"twin_coupling must be one of {TWIN_COUPLINGS}, "
                             f"got {self.twin_coupling!r}")
        step = float(self.step)
        if not math.isfinite(step) or step <= 0.0 or step > MAX_STEP + 1e-15:
            raise ValueError(f"step must be in (0, {MAX_STEP}] s, got {self.step}")
        if not math.isfinite(self.publish_rate) or self.publish_rate <= 0.0:
            raise ValueError(f"publish_rate must be > 0 Hz, got {self.publish_rate}")
        pose = np.asarray(self.initial_pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"initial_pose must be 3 finite numbers (x, y, yaw), "
                             f"got {self.initial_pose!r}")
        if self.initial_pretension is not None and (
                not math.isfinite(self.initial_pretension) or self.initial_pretension <= 0.0):
            raise ValueError(f"initial_pretension must be > 0 N, got {self.initial_pretension}")


@dataclass(frozen=True)
class WinchReading:
    """What the drive and the load cell of one winch report (thesis WinchState)."""

    name: str
    shaft_angle: float      # theta_s, rad (encoder)
    drum_angle: float       # theta_w, rad (encoder)
    drum_velocity: float    # theta_w_dot, rad/s
    measured_force: float   # f_m, N (load cell, eq. 2.8)
    true_force: float       # f, N (simulation truth, for logging and tests)
    slack: bool             # the cable is slack (true force clipped at 0)


def _pose6(state: np.ndarray) -> np.ndarray:
    yaw = (float(state[2]) + math.pi) % (2.0 * math.pi) - math.pi
    return np.array([state[0], state[1], 0.0, 0.0, 0.0, yaw])


def _pose_rate6(state: np.ndarray) -> np.ndarray:
    """d eta / dt of a planar state (x, y, psi, u, v, r): eta_dot = R(psi) nu (eq. 2.6)."""
    psi, u, v, r = float(state[2]), float(state[3]), float(state[4]), float(state[5])
    c, s = math.cos(psi), math.sin(psi)
    return np.array([c * u - s * v, s * u + c * v, 0.0, 0.0, 0.0, r])


class BasinSimulation:
    """Hybrid platform + winches + sensors, and the ideal unpartitioned twin.

    Args:
        config: the simulator configuration.
        rig: the rig (exit points, anchors, nominal winch parameters, cable names).
        ideal_model: the twin's own numerical substructure model, fresh (not started; the
            simulation starts it at release and owns it); None = the twin has no load. It
            must not be shared with the hybrid loop's model: a stateful model follows one
            motion.
        model_clock: the time the model is given for a simulation time (default: the same);
            the simulator node passes ROS time, as the numerical_substructure node sees it.

    Raises ParameterError (``sim.initial_pretension``) when the initial pretension lies
    outside the rig's [f_min, f_max] of a cable.
    """

    def __init__(self, config: BasinConfig, rig: Rig,
                 ideal_model: SubstructureModel | None = None,
                 model_clock: ModelClock | None = None):
        if config.initial_pretension is not None:
            check_force_in_bounds(rig, "sim.initial_pretension", config.initial_pretension)
        if ideal_model is not None and not isinstance(ideal_model, SubstructureModel):
            raise TypeError(f"ideal_model must implement SubstructureModel, "
                            f"got {type(ideal_model).__name__}")
        self.config = config
        self.rig = rig
        self._ideal_model = ideal_model
        self._twin_model_name = f"the twin's model {type(ideal_model).__name__}"
        self._model_clock = model_clock if model_clock is not None else float
        self._twin_wrench = np.zeros(3)     # planar load on the twin at its present state
        self._step = float(config.step)
        self._model = PlatformModel(config.platform)
        self._exit_points = rig.exit_points
        self._anchors = rig.anchors
        # Per cable (exit x, exit y, anchor x, anchor y, vertical span squared), as floats.
        self._cable_geometry = tuple(
            (float(exit_point[0]), float(exit_point[1]), float(anchor[0]), float(anchor[1]),
             float(exit_point[2] - anchor[2]) ** 2)
            for exit_point, anchor in zip(self._exit_points, self._anchors))
        self._steps_taken = 0
        self._released = False
        self._release_time: float | None = None
        x0, y0, yaw0 = (float(value) for value in config.initial_pose)
        self._state = np.array([x0, y0, yaw0, 0.0, 0.0, 0.0])
        self._twin_state = self._state.copy()

        streams = np.random.SeedSequence(config.seed).spawn(rig.cable_count + 1)
        self._mocap = MotionCapture(config.mocap, np.random.default_rng(streams[0]))
        self._load_cells = tuple(LoadCell(config.load_cell, np.random.default_rng(stream))
                                 for stream in streams[1:])
        self._encoder = Encoder(config.encoder_counts)

        pretension = rig.safe_pretension if config.initial_pretension is None \
            else config.initial_pretension
        _, lengths, _ = cable_vectors(_pose6(self._state), self._exit_points, self._anchors)
        plants = []
        for winch, length in zip(rig.winches, lengths):
            parameters = config.winch.apply(winch.drum_radius, winch.drum_radius_growth,
                                            winch.spring_stiffness, winch.spring_offset)
            plant = WinchPlant(parameters, cable_length=float(length), drum_angle=0.0, time=0.0)
            plant.hold(plant.static_shaft_angle(pretension))
            plants.append(plant)
        self._plants = tuple(plants)
        self._ideal_actuators = IdealActuators(
            [pretension] * rig.cable_count, rig.force_min, rig.force_max) \
            if config.actuators == "ideal" else None
        self._platform_load = self._hybrid_load if self._ideal_actuators is None \
            else self._ideal_load
        self._step_forces: tuple[float, ...] = ()             # ideal f over the sub-step
        self._step_shaft_angles = [0.0] * rig.cable_count      # theta_s over the sub-step
        self._length_rates = [0.0] * rig.cable_count           # l_dot at the last step, m/s
        self._length_accelerations = [0.0] * rig.cable_count   # its finite difference, m/s^2
        self._mocap.sample_interval(0.0, _pose6(self._state), 0.0, _pose6(self._state))
        if ideal_model is not None:       # start-up: the initial conditions of the twin's model
            model_time = self._model_clock(0.0)
            ideal_model.start(model_time, _pose6(self._twin_state), _pose_rate6(self._twin_state))
            self._twin_wrench = self._twin_model_step(model_time, self._twin_state)

    # ------------------------------------------------------------------ inputs
    def _cable_index(self, cable: int | str) -> int:
        if isinstance(cable, str):
            names = self.rig.cable_names
            if cable not in names:
                raise ValueError(f"unknown cable '{cable}' (rig has {list(names)})")
            return names.index(cable)
        if isinstance(cable, bool) or not isinstance(cable, (int, np.integer)) \
                or not 0 <= cable < self.rig.cable_count:
            raise ValueError(f"cable index must be in [0, {self.rig.cable_count}), got {cable!r}")
        return int(cable)

    def command(self, cable: int | str, time: float, shaft_angle: float) -> None:
        """theta_c for ``cable`` (index or name), received by its drive at ``time`` (s).

        The shaft follows it after the servo delay (J-3 eq. 1). Raises ValueError for an
        unknown cable, a non-finite value or a time before that cable's previous command.
        With ideal actuators there are no drives to command: RuntimeError.
        """
        if self._ideal_actuators is not None:
            raise RuntimeError("the simulation has ideal actuators: it takes target forces "
                               "(apply_target_forces), not shaft angles")
        self._plants[self._cable_index(cable)].command(time, shaft_angle)

    def apply_target_forces(self, time: float, forces: Sequence[float]) -> None:
        """f_c (N, rig order) pulls on the hybrid platform from ``time`` (s) on: the ideal
        actuators (module docstring). Raises RuntimeError with winch actuators, ValueError
        for a time before the last f_c's, a wrong length or a force outside [f_min, f_max]."""
        if self._ideal_actuators is None:
            raise RuntimeError("the simulation has winch actuators: command shaft angles")
        self._ideal_actuators.apply(max(float(time), self.time), forces)

    def release(self) -> None:
        """Free both platforms (hybrid and twin) at the current time. Idempotent.

        The twin's model has run since start-up (held at the twin's pose): it goes on."""
        if not self._released:
            self._released = True
            self._release_time = self.time

    # ------------------------------------------------------------------ dynamics
    def _cable_kinematics(self, state: Sequence[float]) -> list[tuple[float, ...]]:
        """Cable geometry (eq. 2.4) and length rates at a planar state (x, y, psi, u, v, r).

        The platform only moves in the plane (z = roll = pitch = 0), so p_e = p + R_z(psi) r^b
        and this is :func:`reathm_allocation.kinematics.cable_vectors` at that pose, written
        out on floats for the 1 ms hot path (a test checks the two agree). Returns per cable,
        in rig order, the planar (unit_x, unit_y, length, lever_x, lever_y, length_rate).
        """
        # The RK4 stages pass lists of floats; the committed state is an array.
        if type(state) is not list:
            state = state.tolist() if isinstance(state, np.ndarray) else list(map(float, state))
        x, y, psi, u, v, r = state
        c, s = math.cos(psi), math.sin(psi)
        velocity_x, velocity_y = c * u - s * v, s * u + c * v      # p_dot in {a}
        cables = []
        for exit_x, exit_y, anchor_x, anchor_y, span_z_sq in self._cable_geometry:
            lever_x = c * anchor_x - s * anchor_y
            lever_y = s * anchor_x + c * anchor_y
            span_x = exit_x - x - lever_x
            span_y = exit_y - y - lever_y
            length = math.sqrt(span_x * span_x + span_y * span_y + span_z_sq)
            if length < MINIMUM_CABLE_LENGTH:
                raise KinematicsError(f"a cable has zero length at pose {(x, y, psi)}")
            unit_x, unit_y = span_x / length, span_y / length
            # p_e_dot = p_dot + omega x r^a with omega = (0, 0, r); l_dot = -u_i . p_e_dot
            rate = -(unit_x * (velocity_x - r * lever_y) + unit_y * (velocity_y + r * lever_x))
            cables.append((unit_x, unit_y, length, lever_x, lever_y, rate))
        return cables

    def _hybrid_load(self, time: float, state: Sequence[float]) -> tuple[float, float, float]:
        """[Fx, Fy, Mz] of w = sum_i f_i [u_i; r_i^a x u_i] (eq. 2.4) at a stage state, with
        the shaft angles in force over the present (sub-)step."""
        force_x = force_y = moment_z = 0.0
        for (unit_x, unit_y, length, lever_x, lever_y, rate), plant, acceleration, shaft in zip(
                self._cable_kinematics(state), self._plants, self._length_accelerations,
                self._step_shaft_angles):
            force = plant.force_value(time, length, rate, acceleration, shaft)
            force_x += force * unit_x
            force_y += force * unit_y
            moment_z += force * (lever_x * unit_y - lever_y * unit_x)
        return force_x, force_y, moment_z

    def _ideal_load(self, time: float, state: Sequence[float]) -> tuple[float, float, float]:
        """[Fx, Fy, Mz] of eq. 2.4 at a stage state, the cables pulling with the ideal
        actuators' forces in force over the present (sub-)step."""
        force_x = force_y = moment_z = 0.0
        for (unit_x, unit_y, _, lever_x, lever_y, _), force in zip(
                self._cable_kinematics(state), self._step_forces):
            force_x += force * unit_x
            force_y += force * unit_y
            moment_z += force * (lever_x * unit_y - lever_y * unit_x)
        return force_x, force_y, moment_z

    def _twin_model_step(self, model_time: float, state: Sequence[float]) -> np.ndarray:
        """The twin's model stepped to ``model_time`` at a planar state: [Fx, Fy, Mz]."""
        wrench = self._ideal_model.step(model_time, _pose6(state), _pose_rate6(state))
        return check_wrench(wrench, self._twin_model_name)[_PLANAR_INDEX]

    def _advance_twin(self, time: float, new_time: float) -> None:
        """One RK4 step of the twin from ``time`` to ``new_time`` (module docstring: stages 2-4
        are trial steps from a checkpoint at ``time``, then one committed step)."""
        model = self._ideal_model
        if model is None:
            self._twin_state = self._model.rk4_step(time, self._twin_state, self._step,
                                                    lambda *_: (0.0, 0.0, 0.0))
            return
        if self.config.twin_coupling == "step":     # explicit: the load of t_k throughout
            committed = self._twin_wrench
            self._twin_state = self._model.rk4_step(time, self._twin_state, self._step,
                                                    lambda *_: committed)
            self._twin_wrench = self._twin_model_step(self._model_clock(new_time),
                                                      self._twin_state)
            return
        saved = model.checkpoint()
        stage = 0

        def stage_load(stage_time: float, state: Sequence[float]) -> np.ndarray:
            nonlocal stage
            stage += 1
            if stage == 1:                  # the state at `time`: its load is committed
                return self._twin_wrench
            if stage > 2:                   # stage 2 starts from the checkpoint as it is
                model.restore(saved)
            return self._twin_model_step(self._model_clock(stage_time), state)

        self._twin_state = self._model.rk4_step(time, self._twin_state, self._step, stage_load)
        model.restore(saved)
        self._twin_wrench = self._twin_model_step(self._model_clock(new_time), self._twin_state)

    def _advance_hybrid(self, time: float, new_time: float) -> np.ndarray:
        """The hybrid platform's state at ``new_time``: RK4 from ``time``, split where a
        command reaches a shaft inside the step (J-3 eq. (1): theta_s jumps there). Each
        sub-step integrates a load that is smooth in time, with the shaft angles in force
        over it; unsplit, the stages would see a jump at the half step or the end of the step
        only, and the effective servo delay would snap to a half-step grid (seen as the
        in-process loop's damping moving in steps with the command delay)."""
        ideal = self._ideal_actuators
        if ideal is None:
            changes = sorted(change for plant in self._plants
                             for change in plant.shaft_changes_between(time, new_time))
        else:
            changes = ideal.changes_between(time, new_time)
        state = self._state
        start = time
        for end in changes + [new_time]:
            if end <= start:
                continue                   # several shafts change at one instant
            if ideal is None:
                self._step_shaft_angles = [plant.shaft_angle_at(start) for plant in self._plants]
            else:
                self._step_forces = ideal.forces_at(start)
            state = self._model.rk4_step(start, state, end - start, self._platform_load)
            start = end
        if ideal is not None:
            ideal.forget_before(new_time)
        return state

    def _advance_one_step(self) -> None:
        time = self.time
        new_time = (self._steps_taken + 1) * self._step
        previous_state = self._state
        if self._released:
            self._state = self._advance_hybrid(time, new_time)
            self._advance_twin(time, new_time)
        elif self._ideal_model is not None:   # held: the model follows the clock, at rest
            self._twin_wrench = self._twin_model_step(self._model_clock(new_time),
                                                      self._twin_state)
        rates, accelerations = [], []
        for (_, _, length, _, _, rate), previous_rate, plant in zip(
                self._cable_kinematics(self._state), self._length_rates, self._plants):
            acceleration = (rate - previous_rate) / self._step
            plant.step(new_time, length, rate, acceleration)
            rates.append(rate)
            accelerations.append(acceleration)
        self._length_rates, self._length_accelerations = rates, accelerations
        self._steps_taken += 1
        if self._mocap.due_by(new_time):
            self._mocap.sample_interval(time, _pose6(previous_state), new_time,
                                        _pose6(self._state))

    def advance_to(self, time: float) -> float:
        """Integrate in fixed steps up to the last grid point <= ``time`` and return sim.time.

        A ``time`` in the past does nothing.
        """
        time = float(time)
        if not math.isfinite(time):
            raise ValueError(f"time must be finite, got {time}")
        target = math.floor(time / self._step + 1e-6)
        while self._steps_taken < target:
            self._advance_one_step()
        return self.time

    # ------------------------------------------------------------------ outputs
    @property
    def time(self) -> float:
        """Simulation time, s (a multiple of the step)."""
        return self._steps_taken * self._step

    @property
    def step(self) -> float:
        return self._step

    @property
    def released(self) -> bool:
        return self._released

    @property
    def release_time(self) -> float | None:
        return self._release_time

    @property
    def pose(self) -> np.ndarray:
        """True pose of the hybrid platform, (x, y, z, roll, pitch, yaw), yaw in [-pi, pi)."""
        return _pose6(self._state)

    @property
    def velocity(self) -> np.ndarray:
        """Body-frame velocity nu of the hybrid platform, (u, v, w, p, q, r) (w = p = q = 0)."""
        return np.array([self._state[3], self._state[4], 0.0, 0.0, 0.0, self._state[5]])

    @property
    def twin_pose(self) -> np.ndarray:
        """Pose of the ideal unpartitioned twin, as :attr:`pose`."""
        return _pose6(self._twin_state)

    @property
    def twin_velocity(self) -> np.ndarray:
        """Body-frame velocity of the twin, as :attr:`velocity`."""
        s = self._twin_state
        return np.array([s[3], s[4], 0.0, 0.0, 0.0, s[5]])

    @property
    def platform_model(self) -> PlatformModel:
        return self._model

    @property
    def plants(self) -> tuple[WinchPlant, ...]:
        """The true winch plants, in rig order (read their state; command via :meth:`command`)."""
        return self._plants

    @property
    def load_cells(self) -> tuple[LoadCell, ...]:
        return self._load_cells

    @property
    def cable_forces(self) -> np.ndarray:
        """True cable tensions f, N, in rig order."""
        if self._ideal_actuators is not None:
            return np.array(self._ideal_actuators.forces_at(self.time))
        return np.array([plant.force for plant in self._plants])

    def cable_wrench(self) -> np.ndarray:
        """True cable wrench on the hybrid platform, eq. 2.4 w = W(eta) f, shape (6,)."""
        unit_vectors, _, lever_arms = cable_vectors(self.pose, self._exit_points, self._anchors)
        forces = self.cable_forces
        return np.concatenate((unit_vectors.T @ forces,
                               np.cross(lever_arms, unit_vectors).T @ forces))

    def winch_readings(self) -> list[WinchReading]:
        """Per cable, in rig order: encoder angles, drum velocity, load-cell and true force.

        Each call draws new load-cell noise.
        """
        readings = []
        forces = self.cable_forces
        for name, plant, cell, force in zip(self.rig.cable_names, self._plants,
                                            self._load_cells, forces.tolist()):
            readings.append(WinchReading(
                name=name,
                shaft_angle=self._encoder.read(plant.shaft_angle),
                drum_angle=self._encoder.read(plant.drum_angle),
                drum_velocity=plant.drum_velocity,
                measured_force=cell.measure(force, self.time),
                true_force=force,
                slack=plant.slack if self._ideal_actuators is None else False,
            ))
        return readings

    def tare_load_cells(self, cable_names: Sequence[str] = (), *,
                        reference_forces: Sequence[float] | None = None,
                        samples: int = 100) -> np.ndarray:
        """Tare the load cells of ``cable_names`` (empty: every cable) at the current true
        tension (eq. 2.8; C-2 3.3 re-synchronisation), as reathm_msgs/srv/Tare asks.

        ``reference_forces`` are the tensions the operator believes act on those cables, in
        the same order (default: the true ones). Returns the new offsets, N, one per tared
        cable in the order tared (rig order when ``cable_names`` is empty); the other cells
        keep theirs. Raises ValueError, taring nothing, for an unknown or repeated name or a
        ``reference_forces`` of the wrong length.
        """
        if isinstance(cable_names, str):
            raise ValueError(f"cable_names must be a list of names, got the string "
                             f"{cable_names!r}")
        names = list(cable_names)
        unknown = [name for name in names if name not in self.rig.cable_names]
        if unknown:
            raise ValueError(f"unknown cables {unknown} (rig has {list(self.rig.cable_names)})")
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise ValueError(f"cables listed more than once: {repeated}")
        indices = [self._cable_index(name) for name in names] if names \
            else list(range(self.rig.cable_count))
        forces = self.cable_forces[indices]
        references = forces if reference_forces is None else np.asarray(reference_forces, float)
        if references.shape != forces.shape:
            raise ValueError(f"reference_forces must have {forces.size} values (one per tared "
                             f"cable), got {references.size}")
        return np.array([self._load_cells[index].tare(float(force), float(reference),
                                                      self.time, samples)
                         for index, force, reference in zip(indices, forces, references)])

    def pop_pose_samples(self, until: float | None = None) -> list[PoseSample]:
        """Motion-capture samples delivered (acquisition_time + delay <= time) since the last
        call, oldest first; each carries its acquisition time. ``until`` (>= time): those of
        the samples acquired so far that are delivered by then, so that a real-time caller
        sends a sample at its delivery instant, before the physics has caught up with it."""
        if until is not None and until < self.time - 1e-9:   # the step grid's rounding
            raise ValueError(f"until ({until}) is before the simulation time ({self.time})")
        return self._mocap.pop_delivered(self.time if until is None else max(until, self.time))
