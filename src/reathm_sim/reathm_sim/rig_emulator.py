"""The rig emulator: the physics of the basin behind emulated devices that speak the lab's
real protocols, so that the production nodes run exactly as on the rig (DESIGN.md, "rig
emulator"; thesis 2.2: the positioning system and the winch drives are the two edges of the
lab's loop).

One process holds

* the physics: :class:`reathm_sim.basin.BasinSimulation` (the hybrid barge of eq. 2.6, the J-3
  winch plants of eqs. 1-5 with their clocksprings, load cells of eq. 2.8, the ideal
  unpartitioned twin), stepped on its 1 ms grid against the monotonic clock by a thread of its
  own (:class:`RigPhysics`, woken at the 200 Hz publication grid), and advanced further on
  demand by whoever samples it;
* the emulated QTM RT server (:class:`reathm_sim.qtm_emulator.QtmEmulator`) at the motion
  capture's rate (``sim.mocap.rate``, 200 Hz) on its monotonic schedule: frame k scheduled at
  t_k carries the true pose at acquisition a_k = t_k - ``sim.mocap.delay`` (QTM's processing
  latency), linearly interpolated on the 1 ms grid, with the Gaussian noise of
  ``sim.mocap.position_noise`` / ``angle_noise``; QTM's frame time is a_k on the ROS clock in
  us (the emulator knows the truth the client can only estimate);
* the emulated CiA 402 drives (:class:`PhysicsBackedDrive`, one per winch of the bus file
  ``can.*``: node ids, EDS, encoder and load-cell scales, as the bridge has them) on a CAN bus
  served over TCP (:class:`reathm_sim.socketcand_server.SocketcandServer`, python-can's
  socketcand interface on the bridge's side). At every SYNC a drive latches its RPDO target
  theta_c, hands it to its winch plant (which follows after its servo delay tau_cs, J-3
  eq. (1)) and answers with the plant's shaft angle (0x6064), drum angle (encoder object) and
  load-cell force (force object) at that SYNC's instant: a drive samples its encoders when
  the SYNC arrives (CiA 301 synchronous TPDO), however late its answer goes out. The SYNC's
  instant is the time the CAN server received the frame (its socketcand time stamp); the
  physics is read there from its 1 ms history (or advanced to it first, as basin_sim advances
  to a command's receipt time), never at the instant the answer is computed: answered at that
  instant, a drive whose SYNC waited in the emulator's queue (the physics thread catching up,
  2 cores) reported tens of ms of drum motion in one SYNC interval, a feedback fault of the
  bridge ("implausible drum angle ... more than 20 rad/s allows") from a barge whose drums turn
  at a few rad/s.

It publishes nothing of the loop: no platform pose (the QTM client does, from the frames) and
no winch state (the CANopen bridge does, from the TPDOs); the node publishes only
/reathm/sim/* (true pose, ideal twin, true tensions) for comparison and the report.

The experiment sequence is basin_sim's (:class:`reathm_sim.experiment.ExperimentSequencer`):
held at the initial offset until the loop is closed, released, run, finished. On CAN the safe
mode flag of a command is not seen; the emulator takes a target that changed since the drive's
previous SYNC as a followed command, and a drive whose target stood still for
``experiment.command_timeout`` (or that does not follow) as out of the loop: the bridge holds a
still drum at safe pretension with one constant target, while the controllers' commands move
with the load cells' and the motion capture's noise (a SYNC that found no new command repeats
the last target: that alone does not open the loop).

Measurement (no effect on the loop): :class:`FrameToDriveLatency` pairs each RPDO target a
drive latched with the QTM frame that started it, through the chain's stamps (the QTM client's
pose stamp is copied into every message down to theta_c): the age of theta_c at the drive,
counted from QTM's frame time, as ``make demo``'s basin_sim counts it from the acquisition
time.
"""
from __future__ import annotations

import bisect
import contextlib
import ipaddress
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from reathm_common.params import ParameterError, get_int, get_str
from reathm_common.rig import Rig
from reathm_sim.basin import BasinConfig, BasinSimulation
from reathm_sim.cia402_emulator import (
    Cia402DriveEmulator, DeviceState, DriveMechanics, EmulatedDriveRack,
)
from reathm_sim.experiment import ExperimentPlan, ExperimentSequencer, Phase
from reathm_sim.qtm_emulator import BodyPose, QtmEmulator
from reathm_sim.sensors import Encoder, MotionCaptureParameters
from reathm_sim.socketcand_server import SocketcandServer

__all__ = ["plant_without_servo_delay", "RigPhysics", "PhysicsBackedDrive", "RigEmulator",
           "FrameToDriveLatency",
           "SimSample", "rig_endpoints_from_params", "RigEndpoints"]

_CSP = 8                 # modes of operation: cyclic synchronous position
_HISTORY_SECONDS = 2.0   # true poses kept for the QTM frames (they look back sim.mocap.delay)


def plant_without_servo_delay(config: BasinConfig) -> tuple[BasinConfig, float]:
    """The simulator configuration with the winch plants' servo delay moved out, and that
    delay: the emulated drive applies it on its SYNC grid (a CSP drive acts on SYNC), so that
    the shaft the drive reports moves by one target per SYNC as the bridge's plausibility
    check expects of a real drive. Applied between SYNCs instead (at the instant each target
    arrived plus tau_cs), the jitter of the SYNCs' processing put two of the bridge's
    max-speed ramp steps into one reported interval: a feedback fault (seen in the rehearsal)."""
    return replace(config, winch=replace(config.winch, servo_delay=0.0)), config.winch.servo_delay


@dataclass(frozen=True)
class SimSample:
    """What the node publishes on /reathm/sim/* at one instant of the 200 Hz grid."""

    time: float                 # s, sim time
    pose: np.ndarray            # true hybrid pose (x, y, z, roll, pitch, yaw)
    twin_pose: np.ndarray       # the ideal twin's
    forces: tuple[float, ...]   # true tensions, N, rig order


class RigPhysics:
    """BasinSimulation on the monotonic clock, thread-safe: sim time t = monotonic() - epoch.

    :meth:`run` (a thread, woken at each sample of the publication grid, ``sample_rate``)
    advances it on the 1 ms grid to the time then, keeps the true poses of the last seconds
    (for the QTM frames) and the samples of that grid; :meth:`drive_io` and :meth:`pose_at`
    advance it first when they need a later instant. ``sequencer`` releases the platform when
    the loop is closed.
    ``encoder_counts``: the simulator's encoders (``BasinConfig.encoder_counts``), which the
    drives' readings of past instants are quantised with (:meth:`drive_io`)."""

    def __init__(self, sim: BasinSimulation, sequencer: ExperimentSequencer,
                 sample_rate: float = 200.0, clock: Callable[[], float] = time.monotonic,
                 encoder_counts: int = 0):
        self.sim = sim
        self._encoder = Encoder(encoder_counts)
        # Per 1 ms step, per cable: (drum angle, true force) of the plants, for the drives'
        # readings at their SYNC instants (kept as long as the poses).
        self._history_winch: deque[tuple[tuple[float, float], ...]] = deque()
        self._last_sync = [-math.inf] * sim.rig.cable_count
        self.sequencer = sequencer
        self._clock = clock
        self.epoch = clock()
        self._lock = threading.RLock()
        self._history_t: deque[float] = deque()
        self._history_pose: deque[tuple[float, float, float]] = deque()
        self._record_pose()
        self._sample_period = 1.0 / sample_rate
        self._next_sample = 0
        self._samples: deque[SimSample] = deque(maxlen=4096)
        self._last_target: dict[int, float] = {}
        self._last_command_time = [0.0] * sim.rig.cable_count
        self.phase_changes: deque[tuple[Phase, float]] = deque()
        self._stop = threading.Event()
        self.failure: BaseException | None = None

    # ------------------------------------------------------------ time
    def now(self) -> float:
        return self._clock() - self.epoch

    def _record_pose(self) -> None:
        pose = self.sim.pose
        self._history_t.append(self.sim.time)
        self._history_pose.append((float(pose[0]), float(pose[1]), float(pose[5])))
        self._history_winch.append(tuple((plant.drum_angle, plant.force)
                                         for plant in self.sim.plants))
        while self._history_t and self._history_t[0] < self.sim.time - _HISTORY_SECONDS:
            self._history_t.popleft()
            self._history_pose.popleft()
            self._history_winch.popleft()

    def advance(self, target: float) -> None:
        """Step the physics (1 ms grid) up to ``target`` s, recording as it goes."""
        with self._lock:
            sim = self.sim
            while sim.time + sim.step <= target + 1e-9:
                sim.advance_to(sim.time + sim.step)
                self._record_pose()
                while self._next_sample * self._sample_period <= sim.time + 1e-9:
                    self._sample(self._next_sample * self._sample_period)
                    self._next_sample += 1

    def _sample(self, instant: float) -> None:
        sim = self.sim
        self._samples.append(SimSample(instant, sim.pose, sim.twin_pose,
                                       tuple(float(f) for f in sim.cable_forces)))
        before = self.sequencer.phase
        phase = self.sequencer.update(instant)
        if phase is not before:
            if phase is Phase.RUNNING:
                sim.release()
            self.phase_changes.append((phase, instant))

    def pop_samples(self) -> list[SimSample]:
        with self._lock:
            samples = list(self._samples)
            self._samples.clear()
            return samples

    def run(self) -> None:
        """Advance with the clock until :meth:`stop` (the physics thread's body).

        The thread wakes on the publication grid (``sample_rate``), not on every 1 ms step:
        a sample is due only there, and a device that needs a later instant between two
        wake-ups (a SYNC, :meth:`drive_io`) advances the physics to it itself. Waking for
        each step cost a thousand wake-ups a second, each preempting whichever loop node
        ran on that core (the rehearsal runs the whole lab on one computer)."""
        step = self.sim.step
        try:
            while not self._stop.is_set():
                target = self.now()
                # One step per lock: a QTM frame or a SYNC waits for one step, not five.
                while self.sim.time + step <= target + 1e-9 and not self._stop.is_set():
                    self.advance(self.sim.time + step)
                # The next sample's instant, on the step grid (the sample is taken at the
                # first step at or after it): woken before it, the thread would spin.
                due = self._next_sample * self._sample_period
                wake = math.ceil(due / step - 1e-9) * step
                wait = wake - self.now()
                if wait > 0.0:
                    self._stop.wait(wait)    # the next sample is due then: a schedule
        except BaseException as error:       # noqa: BLE001 - reported by the owner
            self.failure = error
            raise

    def stop(self) -> None:
        self._stop.set()

    # ------------------------------------------------------------ devices
    def pose_at(self, instant: float) -> tuple[float, float, float] | None:
        """(x, y, yaw) of the hybrid platform at sim time ``instant``, interpolated linearly
        on the 1 ms grid; None before the kept history."""
        with self._lock:
            if instant > self.sim.time:
                self.advance(instant + self.sim.step)
            times = self._history_t
            if not times or instant < times[0]:
                return None
            index = bisect.bisect_right(times, instant)
            if index >= len(times):
                return self._history_pose[-1]
            t0, t1 = times[index - 1], times[index]
            p0, p1 = self._history_pose[index - 1], self._history_pose[index]
            w = (instant - t0) / (t1 - t0) if t1 > t0 else 0.0
            yaw = p0[2] + w * math.remainder(p1[2] - p0[2], 2.0 * math.pi)
            return (p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1]), yaw)

    def drive_io(self, cable: int, target: float | None,
                 instant: float | None = None) -> tuple[float, float, float]:
        """One SYNC of the drive of ``cable`` at sim time ``instant`` (the SYNC's reception;
        None: now): returns (shaft angle, drum angle from the encoders, load-cell force) at
        that instant, then theta_c ``target`` (rad) reaches the plant from that instant on
        (None: the drive does not follow, the plant holds its shaft where it was).

        The readings are the physics at the SYNC instant, however late this call comes (a
        drive samples when the SYNC arrives): the physics is advanced to the instant when it
        is behind (the grid point at or before it, as ``advance_to``), else read from the
        1 ms history at that grid point. The instant is clamped to [the previous SYNC of this
        drive, now]: causal and in order. The shaft is the plant's ideal shaft at the instant
        (:meth:`WinchPlant.shaft_angle_at`, the targets at the SYNCs they were latched at:
        one target per SYNC, as the bridge expects of a CSP drive). A target whose SYNC the
        physics has already passed acts on the plant from the next 1 ms step (the processing
        delay, < a few ms, lost on the drum's dynamics only)."""
        with self._lock:
            now = self.now()
            instant = now if instant is None else min(max(instant, self._last_sync[cable]), now)
            self._last_sync[cable] = instant
            self.advance(instant)
            sim = self.sim
            plant = sim.plants[cable]
            times = self._history_t
            index = max(0, bisect.bisect_right(times, instant + 1e-9) - 1)
            step_time = times[index]
            drum, force = self._history_winch[index][cable]
            shaft = self._encoder.read(plant.shaft_angle_at(instant))
            reading = (shaft, self._encoder.read(drum),
                       sim.load_cells[cable].measure(force, step_time))
            at = max(instant, self._last_command_time[cable])
            if target is None:
                if self._last_target.get(cable) is not None:
                    sim.command(cable, at, plant.shaft_angle_at(instant))
                    self._last_command_time[cable] = at
                self._last_target[cable] = None
                self.sequencer.on_command(cable, instant, True)
            else:
                moved = self._last_target.get(cable) != target
                sim.command(cable, at, target)
                self._last_command_time[cable] = at
                self._last_target[cable] = target
                if moved:      # a target that stood still for command_timeout is a held one
                    self.sequencer.on_command(cable, instant, False)
            return reading


class PhysicsBackedDrive(Cia402DriveEmulator):
    """An emulated CiA 402 drive (reathm_sim.cia402_emulator: the state machine, PDOs,
    heartbeat, faults) whose shaft is the winch plant of :class:`RigPhysics`: on each SYNC the
    latched target goes to the plant (its servo delay, J-3 eq. (1), is the plant's: the drive
    adds none), and 0x6064, the drum encoder and the force object read the plant's shaft,
    drum and load cell (thesis eq. 2.8) at that SYNC's instant: ``sync_instant`` maps the
    SYNC frame's python-can time stamp (its reception by the CAN server) onto sim time
    (:meth:`RigPhysics.drive_io`). :meth:`cut_link` makes it deaf and mute on the bus (a
    broken cable or connector to this drive)."""

    def __init__(self, network, node_id: int, *, physics: RigPhysics, cable: int,
                 on_target: Callable[[int, float, float], None] | None = None,
                 sync_instant: Callable[[float], float] | None = None, **kwargs: Any):
        self._physics = physics
        self._cable = cable
        self._sync_instant = sync_instant
        self._sync_time: float | None = None
        self._on_target = on_target
        self._measured_force = 0.0
        self._link_cut = False
        self._was_following = False
        super().__init__(network, node_id, **kwargs)

    def cut_link(self, cut: bool = True) -> None:
        """Cut (or restore) this drive's CAN link: no SYNC, RPDO or SDO is heard, no TPDO,
        heartbeat or EMCY is sent."""
        with self._lock:
            self._link_cut = cut
            if cut:
                self.node.nmt.stop_heartbeat()
            elif not self._heartbeat_stopped:
                period_ms = self.node.sdo[0x1017].raw
                if period_ms:
                    self.node.nmt.start_heartbeat(period_ms)

    @property
    def link_cut(self) -> bool:
        with self._lock:
            return self._link_cut

    def _force(self) -> float:
        return self._measured_force

    def _on_sync(self, can_id, data, timestamp) -> None:
        if self._link_cut:
            return
        with self._lock:
            self._sync_time = (self._sync_instant(timestamp)
                               if self._sync_instant is not None and timestamp else None)
        super()._on_sync(can_id, data, timestamp)

    def _on_rpdo(self, pdo_map) -> None:
        if self._link_cut:
            return
        super()._on_rpdo(pdo_map)

    def _on_master_heartbeat(self, can_id, data, timestamp) -> None:
        if self._link_cut:
            return
        super()._on_master_heartbeat(can_id, data, timestamp)

    def _servo_step(self) -> None:
        """J-3 eq. (1) on the SYNC grid: the target latched d = tau_cs / cycle SYNCs ago
        reaches the plant now (the plant itself has no servo delay here, see
        :func:`plant_without_servo_delay`); a drive that does not follow holds its shaft."""
        following = (self._state is DeviceState.OPERATION_ENABLED and self._mode == _CSP)
        target = None
        if following:
            self._delay_line.append(self._target)
            target = self._delay_line[0] * self.mechanics.position_scale
        else:
            self._hold_position()
        instant = self._physics.now() if self._sync_time is None else self._sync_time
        shaft, drum, force = self._physics.drive_io(self._cable, target, instant)
        self._position = int(round(shaft / self.mechanics.position_scale))
        self._drum_angle = drum
        self._measured_force = force
        if following and self._on_target is not None:
            self._on_target(self._cable, self._target * self.mechanics.position_scale,
                            min(instant, self._physics.now()))


class FrameToDriveLatency:
    """The age of theta_c at its drive counted from the QTM frame time of the pose that
    started it (module docstring), from three taps: the frames the QTM emulator sent (their
    frame time and position), the poses the QTM client published (their stamp and position:
    which frame), the commands the winch controllers published (their stamp, the pose's, and
    theta_c), and the targets the drives latched (when, and which theta_c in counts).

    ROS-free and clock-agnostic: every time in s on the ROS clock. Thread-safe.

    The ages of the whole run are kept as a histogram of :data:`AGE_BIN` wide bins up to
    :data:`AGE_LIMIT` (later ones in the last bin): constant memory and a constant-time
    summary, read every second by the node while the drives add to it (a sorted copy of every
    age grew to tens of thousands of values, milliseconds each second under the lock)."""

    AGE_BIN = 1e-4       # s, the median's and p99's resolution
    AGE_LIMIT = 2.0      # s, ages beyond fall in the last bin

    def __init__(self, position_scale: float):
        self._scale = position_scale
        self._lock = threading.Lock()
        self._frames: dict[tuple[int, int], float] = {}
        self._frame_keys: deque[tuple[int, int]] = deque()
        self._pose_to_frame: dict[int, float] = {}
        self._pose_keys: deque[int] = deque()
        self._pending: dict[tuple[int, int], float] = {}     # (cable, counts) -> frame time
        self._pending_keys: deque[tuple[int, int]] = deque()
        self._age_counts = np.zeros(int(round(self.AGE_LIMIT / self.AGE_BIN)) + 1, np.int64)
        self.count = 0
        self.unmatched_poses = 0

    @staticmethod
    def _position_key(x: float, y: float) -> tuple[int, int]:
        return (round(x * 1e7), round(y * 1e7))    # 0.1 um: QTM's float32 mm survive it

    @staticmethod
    def _stamp_key(stamp: float) -> int:
        return round(stamp * 1e6)

    def _remember(self, table: dict, keys: deque, key, value, limit: int = 2000) -> None:
        table[key] = value
        keys.append(key)
        while len(keys) > limit:
            table.pop(keys.popleft(), None)

    def frame_sent(self, frame_time: float, x: float, y: float) -> None:
        with self._lock:
            self._remember(self._frames, self._frame_keys, self._position_key(x, y), frame_time)

    def pose_published(self, stamp: float, x: float, y: float) -> None:
        with self._lock:
            frame_time = self._frames.get(self._position_key(x, y))
            if frame_time is None:
                self.unmatched_poses += 1
                return
            self._remember(self._pose_to_frame, self._pose_keys, self._stamp_key(stamp),
                           frame_time)

    def command_published(self, cable: int, stamp: float, shaft_angle: float) -> None:
        with self._lock:
            frame_time = self._pose_to_frame.get(self._stamp_key(stamp))
            if frame_time is None:
                return
            counts = int(round(shaft_angle / self._scale))
            self._remember(self._pending, self._pending_keys, (cable, counts), frame_time)

    def target_latched(self, cable: int, when: float, shaft_angle: float) -> None:
        with self._lock:
            frame_time = self._pending.pop((cable, int(round(shaft_angle / self._scale))), None)
            if frame_time is not None:
                age_bin = int((when - frame_time) / self.AGE_BIN + 0.5)
                self._age_counts[min(max(age_bin, 0), self._age_counts.size - 1)] += 1
                self.count += 1

    def summary_ms(self) -> dict[str, float] | None:
        with self._lock:
            if not self.count:
                return None
            cumulative = np.cumsum(self._age_counts)
            count = self.count

        def quantile_ms(fraction: float) -> float:
            index = int(np.searchsorted(cumulative, fraction * count))
            return index * self.AGE_BIN * 1e3
        return {"median_ms": quantile_ms(0.5), "p99_ms": quantile_ms(0.99), "count": count}


@dataclass(frozen=True)
class RigEndpoints:
    """Where the emulated devices listen: QTM's RT port and the socketcand daemon."""

    qtm_host: str
    qtm_port: int
    qtm_bodies: tuple[str, ...]
    can_host: str
    can_port: int
    can_bus_name: str


def rig_endpoints_from_params(params: Mapping[str, Any], bridge_interface: str,
                              bridge_channel: str, socketcand_host: str,
                              socketcand_port: int) -> RigEndpoints:
    """The emulated devices at the addresses the production clients are configured with:
    ``qtm.host`` / ``qtm.port`` / ``qtm.body`` (the QTM client's keys) and the bus file's
    socketcand daemon (``can.interface: socketcand``, ``can.socketcand.host`` / ``.port``,
    bus ``can.channel``). Both hosts must be loopback addresses."""
    if bridge_interface != "socketcand":
        raise ParameterError("can.interface", f"the rig emulator serves its drives over "
                                              f"socketcand: set can.interface to socketcand "
                                              f"(is {bridge_interface!r})")
    qtm_host = get_str(params, "qtm.host", "127.0.0.1")
    for key, host in (("qtm.host", qtm_host), ("can.socketcand.host", socketcand_host)):
        try:
            loopback = ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise ParameterError(key, f"the rig emulator listens on a loopback address only "
                                      f"(e.g. 127.0.0.1), got {host!r}")
    return RigEndpoints(qtm_host=qtm_host, qtm_port=get_int(params, "qtm.port", 22223,
                                                            minimum=1, maximum=65535),
                        qtm_bodies=(get_str(params, "qtm.body"),), can_host=socketcand_host,
                        can_port=socketcand_port, can_bus_name=bridge_channel)


class RigEmulator:
    """The whole rig emulator (module docstring): physics thread, QTM server, CAN server and
    drives. ``start()`` builds and starts them; ``stop()`` ends them all."""

    def __init__(self, sim: BasinSimulation, plan: ExperimentPlan, rig: Rig, bridge_config,
                 mocap: MotionCaptureParameters, endpoints: RigEndpoints, *,
                 servo_delay: float = 0.0, wall_clock: Callable[[], float] = time.time,
                 seed: int = 0, encoder_counts: int = 0):
        self.rig = rig
        self.endpoints = endpoints
        self.mocap = mocap
        self._bridge_config = bridge_config
        self._servo_delay = servo_delay
        self.physics = RigPhysics(sim, ExperimentSequencer(plan, rig.cable_count),
                                  sample_rate=mocap.rate, encoder_counts=encoder_counts)
        # The ROS clock at sim time 0 (the node's clock is the system clock).
        self.wall_epoch = wall_clock() - self.physics.now()
        self._rng = np.random.default_rng(seed)
        self.latency = FrameToDriveLatency(bridge_config.winches[0].position_scale)
        self.cables = {winch.name: rig.cable_names.index(winch.name)
                       for winch in bridge_config.winches}
        missing = sorted(set(rig.cable_names) - set(self.cables))
        if missing:
            raise ParameterError("can.winches", f"the bus has no drive for the rig's cables "
                                                f"{missing}: every cable needs its winch")
        self.qtm: QtmEmulator | None = None
        self.can_server: SocketcandServer | None = None
        self.rack: EmulatedDriveRack | None = None
        self.drives: dict[str, PhysicsBackedDrive] = {}
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------ clocks
    def ros_time(self, sim_time: float) -> float:
        return self.wall_epoch + sim_time

    def sync_sim_time(self, frame_timestamp: float) -> float:
        """Sim time of a CAN frame's python-can time stamp (the CAN server stamps what it
        receives with ``time.time()``, the ROS clock here)."""
        return frame_timestamp - self.wall_epoch

    def _frame_sim_time(self, scheduled_monotonic: float) -> float:
        """Sim time of a QTM frame's acquisition: scheduled minus QTM's latency."""
        return scheduled_monotonic - self.physics.epoch - self.mocap.delay

    # ------------------------------------------------------------ QTM
    def _frame_poses(self, elapsed: float) -> dict[str, BodyPose]:
        acquisition = self._frame_sim_time(self.qtm.start_time + elapsed)
        pose = self.physics.pose_at(acquisition)
        if pose is None:
            return {}
        noise = self.mocap.position_noise
        x, y, yaw = pose
        if noise > 0.0:
            x, y = x + self._rng.normal(0.0, noise), y + self._rng.normal(0.0, noise)
        if self.mocap.angle_noise > 0.0:
            yaw += self._rng.normal(0.0, self.mocap.angle_noise)
        frame_time = self.ros_time(acquisition)
        # What QTM puts on the wire: float32 mm (the client's m back from it).
        sent_x = float(np.float32(x * 1000.0)) / 1000.0
        sent_y = float(np.float32(y * 1000.0)) / 1000.0
        self.latency.frame_sent(frame_time, sent_x, sent_y)
        return {name: BodyPose.from_euler((x, y, 0.0), yaw=yaw)
                for name in self.endpoints.qtm_bodies}

    def _frame_time_us(self, frame_number: int, scheduled: float) -> int:
        return round(self.ros_time(self._frame_sim_time(scheduled)) * 1e6)

    # ------------------------------------------------------------ life cycle
    def start(self) -> RigEmulator:
        try:
            self._thread = threading.Thread(target=self.physics.run, name="rig-physics",
                                            daemon=True)
            self._thread.start()
            self.can_server = SocketcandServer(self.endpoints.can_host, self.endpoints.can_port,
                                               self.endpoints.can_bus_name).start()
            self.rack = EmulatedDriveRack(self.can_server.bus, [])
            sim = self.physics.sim
            for winch in self._bridge_config.winches:
                cable = self.cables[winch.name]
                plant = sim.plants[cable]
                mechanics = DriveMechanics(position_scale=winch.position_scale,
                                           drum_scale=winch.drum_angle.scale,
                                           force_scale=winch.force.scale,
                                           servo_delay=self._servo_delay,
                                           spring_stiffness=winch.spring_stiffness,
                                           spring_offset=winch.spring_offset,
                                           default_cycle_period=self._bridge_config.sync_period)
                self.drives[winch.name] = self.rack.drives[winch.node_id] = PhysicsBackedDrive(
                    self.rack.network, winch.node_id, physics=self.physics, cable=cable,
                    on_target=self._target_latched, sync_instant=self.sync_sim_time,
                    eds=winch.eds_path, mechanics=mechanics,
                    shaft_angle=plant.shaft_angle, drum_angle=plant.drum_angle,
                    drum_object=(winch.drum_angle.index, winch.drum_angle.subindex),
                    force_object=(winch.force.index, winch.force.subindex))
            self.qtm = QtmEmulator(self.endpoints.qtm_bodies, self._frame_poses,
                                   frequency=self.mocap.rate, frame_time=self._frame_time_us,
                                   host=self.endpoints.qtm_host,
                                   port=self.endpoints.qtm_port).start()
        except BaseException:
            self.stop()
            raise
        return self

    # ------------------------------------------------------------ fault injection
    def set_qtm_link(self, online: bool) -> None:
        """The positioning computer's link: offline, every QTM RT connection is aborted and
        none is accepted (a pulled cable, QTM stopped); online, QTM listens again."""
        if online:
            self.qtm.start_listening()
        else:
            self.qtm.stop_listening()
            self.qtm.cut_connections()

    def set_drive_link(self, winch: str, online: bool) -> None:
        """The CAN link of the drive of ``winch`` (:meth:`PhysicsBackedDrive.cut_link`);
        KeyError naming the drives there are for another name."""
        drive = self.drives.get(winch)
        if drive is None:
            raise KeyError(f"no drive of winch {winch!r} on the bus (drives: "
                           f"{', '.join(sorted(self.drives))})")
        drive.cut_link(not online)

    def _target_latched(self, cable: int, target: float, instant: float) -> None:
        self.latency.target_latched(cable, self.ros_time(instant), target)

    def stop(self) -> None:
        self.physics.stop()
        if self.qtm is not None:
            with contextlib.suppress(Exception):
                self.qtm.stop()
        if self.rack is not None:
            with contextlib.suppress(Exception):
                self.rack.close()
        if self.can_server is not None:
            self.can_server.stop()
        if self._thread is not None:
            self._thread.join(2.0)

    @property
    def phase(self) -> Phase:
        return self.physics.sequencer.phase
