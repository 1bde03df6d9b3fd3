"""CanopenBridge: the DDS <-> CAN edge of the winches of one bus, without ROS.

``CanopenBridge(bus, params)`` takes a python-can bus (SocketCAN on the rig, ``virtual`` in
tests) and the node's flat parameter dict (see :mod:`.config`). ``start()`` brings every drive
up, ``command({winch: shaft_angle})`` sets the commanded shaft angles theta_c, ``states()``
returns what the drives report, ``stop()`` shuts them down. ``init()``, ``halt()`` and
``recover()`` are the services of ros2_canopen's CiA 402 driver.

Protocol (canopen library over python-can):

* bring-up per node, each step with its own error: NMT pre-operational, SDO device type check,
  heartbeat producer time 0x1017, heartbeat consumer 0x1016 (the drive watches the bridge),
  cycle period 0x1006, modes of operation 0x6060 = 8 (cyclic synchronous position) checked in
  0x6061, interpolation period 0x60C2, TPDO mapping (statusword 0x6041, position actual
  0x6064 and every configured drum/force object held by the node, synchronous every SYNC),
  RPDO 1 mapping (controlword 0x6040 and target position 0x607A, synchronous), NMT start
  confirmed by heartbeat, first TPDO, then the CiA 402 state machine to OPERATION ENABLED with
  ``can.transition_timeout`` on every transition;
* one cycle thread at ``can.sync_period``: RPDO 1 of every drive, then SYNC (the library's SYNC
  producer, ``network.sync.transmit()``), and every ``can.master_heartbeat_period`` the bridge's
  heartbeat. RPDOs are synchronous, so a command given between two cycles is sent with the
  next cycle and acted on by the drive at that cycle's SYNC; the drive answers with its TPDOs
  sampled at the same SYNC;
* supervision in the same thread: heartbeat consumer (``can.heartbeat_timeout``), stale TPDO
  feedback (``can.feedback_timeout``), stale commands (``can.command_timeout``); EMCY, NMT
  state changes and CiA 402 faults are handled as they arrive.

Safe pretension. The bridge does not know the force-to-angle map the winch controller uses, so
it holds a cable at safe pretension with the feedforward law of J-3 eq. (7) with f_c the safe
pretension: theta_c = theta_w + f_safe / k_theta_r + theta_0, from the latest drum reading of
that winch (re-evaluated every cycle while the drum encoder is fresh, so the tension stays
put if the platform moves), reached from the last sent target at ``can.safe_ramp_speed`` so
that the shaft does not jump. It is held on every winch when

* any winch has a latched fault: drive FAULT or an EMCY, lost heartbeat, NMT state change,
  stale TPDO feedback, a bus error. Commands are then refused until ``recover()`` (CiA 402
  fault reset, re-enable), after which safe pretension is held until fresh commands arrive;
* the input is bad: a non-finite or out-of-range command (rejected with CommandError), or a
  winch whose command is older than ``can.command_timeout``. This is not latched: once every
  winch has a fresh command newer than the bad one, commands are followed again;
* no command has arrived yet after start() or recover().

Bounded targets. Whatever arrives on the bus, every target the cycle sends is bounded twice:

* force window: the static clockspring term of J-3 eq. (5), k_theta_r (theta_c - theta_w -
  theta_0), lies in [f_min, f_max] at the last plausible drum angle theta_w (a command outside
  is clamped and counted; safe pretension lies strictly inside);
* rate: a target moves at most ``max_speed`` x ``sync_period`` (``safe_ramp_speed`` towards
  safe pretension) from the last target sent, in every mode.

A target that starts outside the window (a slack cable at bring-up, where the first target is
the drive's own position so that enabling does not jump) only moves towards it. A drive that
the bridge had enabled and that reports another state (FAULT, QUICK STOP ACTIVE: it may not
act on the target, or may still) is sent a target that moves, rate-limited, towards its
plausible actual position clamped into the window, so that it resumes near where it is; while
the bridge brings a drive up, the target follows its plausible actual position (bumpless).

Plausible feedback. The first plausible shaft position and drum angle are read by SDO at
bring-up (a TPDO received before is ignored). A shaft position or drum angle that moved
further from the last plausible one than ``max_speed`` allows in the time between (at least
one SYNC period, at most ``can.feedback_timeout``) is refused: the reference keeps the last
plausible value, the fault is latched ("implausible ... angle"), and recover() is refused
while the latest sample is still implausible. A drive answers each SYNC once, so motion
credit is given once per SYNC interval: a second sample of a signal in one interval that moved
is dropped (counted in ``rejected_frames``), and a burst of plausible-looking frames cannot walk
the reference faster than the drum could move. A frame whose length is not what its COB-ID
carries (TPDO: the mapped length; heartbeat 1, EMCY 8, SDO response 8, NMT 2 bytes) and any
frame on a COB-ID that only this bridge sends (its RPDOs) is rejected before the CANopen
library sees it, counted in ``status().rejected_frames`` and reported (WARN). 29-bit frames
are not CANopen's: ignored.

Diagnostics. The first report of every latched fault is kept apart (``latched_faults``,
cleared by recover() and start()) and comes first out of ``drain_diagnostics()``, so that no
flood of events pushes it out. An event identical to one reported within the last second
(level, winch, message, code) is not reported again; the repeats are reported once with their
number (``DiagnosticEvent.count``) when that second is over.

stop() wins: called from another thread while start() or recover() runs, it makes them give
up before their next step or wait (BringUpCancelled, naming no drive as the cause), waits until
they have, and then shuts down.

``halt()`` sends every drive to QUICK STOP ACTIVE (the shaft holds its position);
``recover()`` brings them back (transition 16).
"""
from __future__ import annotations

import enum
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import can
import canopen
from canopen.emcy import EmcyError
from canopen.pdo import PdoMap

from reathm_common.waiting import wait_until

from . import cia402
from .config import BridgeConfig, bridge_config_from_params
from .diagnostics import DiagnosticEvent, DiagnosticLevel
from .drive import NMT_OPERATIONAL, NodeLink, WinchDrive, WinchDriveState
from .errors import BridgeError, BridgeStateError, BringUpCancelled, BringUpError, CommandError

__all__ = ["CanopenBridge", "BridgePhase", "BridgeStatus", "open_bus"]

logger = logging.getLogger(__name__)

_INT32_MIN, _INT32_MAX = -(2 ** 31), 2 ** 31 - 1
_MAX_TRANSITIONS = 8
_REPEAT_WINDOW = 1.0         # s, an identical event within this time is counted, not reported
_MAX_REPEAT_KEYS = 2000      # distinct events tracked for repeats (older ones are summarised)
_MAX_LATCHED_REPORTS = 64    # first reports of latched faults kept apart from the buffers
_EVENT_BUFFER = 1000
# Data length of the frames of a node's CANopen services (CiA 301), by COB-ID base.
_SERVICE_LENGTHS = ((0x700, 1, "heartbeat"), (0x080, 8, "EMCY"), (0x580, 8, "SDO response"))
_NMT_LENGTH = 2


class BridgePhase(enum.Enum):
    IDLE = "idle"            # constructed, never started
    STARTING = "starting"
    RUNNING = "running"
    HALTED = "halted"        # quick stop after halt()
    STOPPED = "stopped"


@dataclass(frozen=True)
class BridgeStatus:
    phase: BridgePhase
    following_commands: bool       # commands go to the drives (no safe pretension)
    accepting_commands: bool       # False while a latched fault waits for recover()
    safe_pretension_reason: str    # why safe pretension is held, "" when following
    bus_error: str                 # current bus error, "" when the bus works
    cycles: int                    # SYNC cycles sent since start()
    overruns: int                  # cycles that started late by more than one period
    rejected_frames: int = 0       # frames of the wrong length or on the bridge's own COB-IDs
    implausible_samples: int = 0   # shaft / drum samples refused as faster than max_speed
    limited_commands: int = 0      # commands clamped into the force window or rate-limited
    latched_faults: tuple[str, ...] = ()   # first report of each latched fault, oldest first


def open_bus(params: Mapping[str, Any] | BridgeConfig) -> can.BusABC:
    """The python-can bus of ``can.interface``, ``can.channel`` and ``can.bitrate``."""
    config = params if isinstance(params, BridgeConfig) else bridge_config_from_params(params)
    if config.interface == "virtual":
        return can.Bus(interface="virtual", channel=config.channel)
    return can.Bus(interface=config.interface, channel=config.channel, bitrate=config.bitrate)


class _BusListener(can.Listener):
    """The only receiver of the bridge's bus: reports error frames and receive errors (keeps a
    failing receiver from spinning), screens every frame (:meth:`CanopenBridge._screen`) and
    hands the good ones to the CANopen library."""

    def __init__(self, bridge: CanopenBridge):
        self._bridge = bridge

    def on_message_received(self, msg: can.Message) -> None:
        bridge = self._bridge
        if msg.is_error_frame:
            bridge._error_frame(msg)
            return
        bridge._receive_ok()
        if msg.is_remote_frame or msg.is_extended_id:
            return   # CANopen uses 11-bit data frames; RTR is the producer's business
        if not bridge._screen(msg):
            return
        try:
            bridge._network.notify(msg.arbitration_id, msg.data, msg.timestamp)
        except Exception as error:   # a callback failed on this frame: report, go on
            bridge._frame_failed(msg, error)

    def on_error(self, exc: Exception) -> None:
        # Handled here, so that the notifier keeps trying (the bus may come back) and the
        # library's Network.check() does not re-raise it on every later send.
        self._bridge._bus_failure("receive failed", exc)
        notifier = self._bridge._network.notifier
        if notifier is not None:
            notifier.exception = None
        self._bridge._stop_cycle.wait(0.1)

    def stop(self) -> None:
        """Nothing to release: the bus belongs to the bridge's caller."""


class CanopenBridge:
    """The CANopen edge of one bus (see the module docstring)."""

    def __init__(self, bus: can.BusABC, config: Mapping[str, Any] | BridgeConfig):
        self.config = config if isinstance(config, BridgeConfig) else bridge_config_from_params(config)
        self._bus = bus
        self._network = canopen.Network(bus)
        self._network.NOTIFIER_CYCLE = 0.05   # receive timeout: bounds how long stop() waits
        # Every frame passes the bridge's screening first (it forwards to the library).
        self._network.listeners = [_BusListener(self)]
        self._lock = threading.RLock()
        self._changed = threading.Condition(self._lock)
        self._stop_requested = threading.Event()
        self._bringing_up = 0            # start() / recover() calls in progress
        self._links: dict[int, NodeLink] = {
            node.node_id: NodeLink(self._network, node, self.config.object_dictionaries[node.node_id],
                                   self.config.sdo_timeout, self._on_heartbeat, self._on_emcy,
                                   self._on_tpdo, self._on_bad_tpdo, self._cancel_reason)
            for node in self.config.nodes}
        # COB-ID -> (expected data length, None: never accepted; what it is)
        self._frame_rules: dict[int, tuple[int | None, str]] = {0: (_NMT_LENGTH, "NMT command")}
        for link in self._links.values():
            for base, length, what in _SERVICE_LENGTHS:
                self._frame_rules[base + link.node_id] = (length, f"{what} of {link.label}")
        self._drives: dict[str, WinchDrive] = {
            winch.name: WinchDrive(winch, self._links[winch.node_id],
                                   self._links[winch.drum_angle.node_id],
                                   self._links[winch.force.node_id])
            for winch in self.config.winches}
        self._winches_of_node: dict[int, list[str]] = {node_id: [] for node_id in self._links}
        for winch in self.config.winches:
            for node_id in (winch.node_id, winch.drum_angle.node_id, winch.force.node_id):
                if winch.name not in self._winches_of_node[node_id]:
                    self._winches_of_node[node_id].append(winch.name)
        self._events: deque[DiagnosticEvent] = deque(maxlen=_EVENT_BUFFER)
        self._undrained: deque[DiagnosticEvent] = deque(maxlen=_EVENT_BUFFER)
        self._latched_reports: list[DiagnosticEvent] = []
        self._undrained_latched: list[DiagnosticEvent] = []
        self._repeats: dict[tuple, list] = {}   # key -> [reported at, repeats, event]
        self._next_repeat_flush = -math.inf
        self._rejected_frames = 0
        self._implausible_samples = 0
        self._limited_commands = 0
        self._diagnostics_callbacks: list[Callable[[DiagnosticEvent], None]] = []
        self._cycle_callbacks: list[Callable[[int], None]] = []
        self._phase = BridgePhase.IDLE
        self._cycle_thread: threading.Thread | None = None
        self._stop_cycle = threading.Event()
        self._cycle_count = 0
        self._syncs_sent = 0            # SYNCs sent since construction (never reset)
        self._overruns = 0
        self._supervising = False
        self._accepting = False
        self._latched_reason = ""
        self._input_fault_reason = ""
        self._input_fault_time = -math.inf
        self._following = False
        self._bus_error = ""
        self._error_frames = 0
        self._internal_errors: set[str] = set()

    # ================================================================ public API
    @property
    def winch_names(self) -> tuple[str, ...]:
        return self.config.winch_names

    @property
    def phase(self) -> BridgePhase:
        with self._lock:
            return self._phase

    def start(self) -> None:
        """Bring every node up and every drive to OPERATION ENABLED (the ~/init service).

        Raises BringUpError naming the drive (or node) and the step that failed; the bridge is
        then stopped, with every drive it had enabled shut down again. Raises BringUpCancelled
        when stop() is called meanwhile (stop() then shuts down and returns once this has).
        """
        with self._lock:
            if self._phase in (BridgePhase.STARTING, BridgePhase.RUNNING, BridgePhase.HALTED):
                raise BridgeStateError(f"start(): the bridge is already {self._phase.value}")
            self._phase = BridgePhase.STARTING
            self._stop_requested.clear()
            self._reset_session()
            self._bringing_up += 1
        try:
            try:
                if self._network.notifier is None:
                    self._network.connect()
                for link in self._links.values():
                    self._configure(link)
                for drive in self._drives.values():
                    self._prepare_outputs(drive)
                self._check_cancel()
                self._start_cycle_thread()
                self._start_nodes(list(self._links.values()))
                for drive in self._drives.values():
                    self._enable(drive)
                with self._lock:
                    self._check_cancel()     # under the lock: stop() cannot come in between
                    self._phase = BridgePhase.RUNNING
                    self._accepting = not self._latched_reason   # a bring-up fault stays latched
                    self._supervising = True
                    self._report(DiagnosticLevel.OK, None,
                                 f"{len(self._drives)} drives OPERATION ENABLED, SYNC every "
                                 f"{self.config.sync_period * 1000:.1f} ms; holding safe "
                                 "pretension until commands arrive")
            except BaseException as error:
                if self._stop_requested.is_set():   # stop() shuts down once we are out
                    if isinstance(error, BringUpCancelled):
                        raise
                    raise BringUpCancelled("stop() was called") from error
                if isinstance(error, BringUpError):
                    self._report(DiagnosticLevel.ERROR, error.winch, str(error))
                self._shutdown(reason="bring-up failed")
                raise
        finally:
            with self._lock:
                self._bringing_up -= 1
                self._changed.notify_all()

    def init(self) -> None:
        """The ~/init service: same as start()."""
        self.start()

    def command(self, shaft_angles: Mapping[str, float]) -> bool:
        """Set commanded shaft angles theta_c (rad) for some or all winches.

        Returns True when the commands are followed, False when the bridge holds safe
        pretension (a latched fault, halted, not running, or waiting for a fresh command of
        every winch). A non-finite or out-of-range angle raises CommandError after sending
        every winch to safe pretension; an unknown winch raises CommandError.
        """
        now = time.monotonic()
        for name in shaft_angles:
            if name not in self._drives:
                raise CommandError(name, f"no such winch on this bus (has {list(self.winch_names)})")
        with self._lock:
            for name, angle in shaft_angles.items():
                drive = self._drives[name]
                problem = ""
                try:
                    value = float(angle)
                except (TypeError, ValueError):
                    value, problem = math.nan, f"not a number: {angle!r}"
                if not problem and not math.isfinite(value):
                    problem = f"not finite: {value}"
                if not problem:
                    counts = drive.config.counts_from_shaft_angle(value)
                    if not _INT32_MIN <= counts <= _INT32_MAX:
                        problem = f"{value} rad is outside the 32-bit target position range"
                if problem:
                    self._input_fault(f"rejected command for {name}: {problem}", now)
                    raise CommandError(name, problem)
            for name, angle in shaft_angles.items():
                drive = self._drives[name]
                drive.command_angle = float(angle)
                drive.command_time = now
            return self._following_possible(now)

    def states(self) -> dict[str, WinchDriveState]:
        """The latest state of every winch (shaft, drum, force, CiA 402 state, fault, stamp)."""
        with self._lock:
            running = self._phase is BridgePhase.RUNNING
            return {name: drive.state(running) for name, drive in self._drives.items()}

    def status(self) -> BridgeStatus:
        with self._lock:
            if self._following:
                reason = ""
            elif self._latched_reason:
                reason = self._latched_reason
            elif self._input_fault_reason:
                reason = self._input_fault_reason
            elif self._phase is not BridgePhase.RUNNING:
                reason = f"bridge {self._phase.value}"
            else:
                reason = "waiting for a fresh command of every winch"
            return BridgeStatus(phase=self._phase, following_commands=self._following,
                                accepting_commands=self._accepting,
                                safe_pretension_reason=reason, bus_error=self._bus_error,
                                cycles=self._cycle_count, overruns=self._overruns,
                                rejected_frames=self._rejected_frames,
                                implausible_samples=self._implausible_samples,
                                limited_commands=self._limited_commands,
                                latched_faults=tuple(event.message
                                                     for event in self._latched_reports))

    def halt(self) -> None:
        """The ~/halt service: every enabled drive to QUICK STOP ACTIVE (shaft held where it
        is), commands refused until recover()."""
        with self._lock:
            if self._phase is BridgePhase.HALTED:
                return
            if self._phase is not BridgePhase.RUNNING:
                raise BridgeStateError(f"halt(): the bridge is {self._phase.value}, not running")
            self._phase = BridgePhase.HALTED
            self._accepting = False
            halting = [drive for drive in self._drives.values()
                       if drive.cia402_state is cia402.Cia402State.OPERATION_ENABLED]
            for drive in halting:
                drive.enabled = False
                drive.controlword = cia402.CW_QUICK_STOP
        for drive in halting:
            reached = self.wait_until(
                lambda d=drive: d.cia402_state in (cia402.Cia402State.QUICK_STOP_ACTIVE,
                                                   cia402.Cia402State.SWITCH_ON_DISABLED)
                or d.cia402_state.is_fault, self.config.transition_timeout)
            if not reached or drive.cia402_state.is_fault:
                error = BringUpError(drive.name, drive.link.node_id, "quick stop",
                                     f"QUICK STOP ACTIVE not reached within "
                                     f"{self.config.transition_timeout} s: drive reports "
                                     f"{drive.cia402_state.label}")
                self._report(DiagnosticLevel.ERROR, drive.name, str(error))
                raise error
        self._report(DiagnosticLevel.WARN, None,
                     "halted: every drive in QUICK STOP ACTIVE; recover() to resume")

    def recover(self) -> None:
        """The ~/recover service: clear faults (CiA 402 fault reset), restart nodes that lost
        their NMT state, re-enable every drive; then hold safe pretension until fresh commands.

        Raises BridgeError while the bus still fails, BringUpError naming the drive and step
        that did not recover (step "check feedback" while a shaft or drum reading is still
        implausible: stop() and start() to take it as the new reference), BringUpCancelled
        when stop() is called meanwhile.
        """
        with self._lock:
            if self._phase not in (BridgePhase.RUNNING, BridgePhase.HALTED):
                raise BridgeStateError(f"recover(): the bridge is {self._phase.value}; "
                                       "use start()")
            if self._bus_error:
                raise BridgeError(f"recover(): the bus still fails ({self._bus_error})")
            for drive in self._drives.values():
                for signal, why in drive.implausible.items():
                    error = BringUpError(drive.name, drive.link.node_id, "check feedback",
                                         f"the {signal} is still implausible ({why}); stop() "
                                         "and start() to take it as the new reference")
                    self._report(DiagnosticLevel.ERROR, drive.name, str(error))
                    raise error
            self._bringing_up += 1
        try:
            self._recover()
        finally:
            with self._lock:
                self._bringing_up -= 1
                self._changed.notify_all()

    def _recover(self) -> None:
        with self._lock:
            self._check_cancel()
            self._accepting = False
            self._latched_reason = ""
            self._latched_reports.clear()
            for drive in self._drives.values():
                drive.fault = ""
                drive.fault_kinds.clear()
                drive.enabled = False
                drive.supervised = False
            restart = [link for link in self._links.values()
                       if link.heartbeat_lost or link.heartbeat_state != NMT_OPERATIONAL]
            for link in restart:
                link.heartbeat_lost = False
                link.forget_feedback()
        try:
            for link in restart:
                self._configure(link)
            if restart:
                self._start_nodes(restart)
            for drive in self._drives.values():
                self._enable(drive)
        except BringUpCancelled:
            raise
        except BringUpError as error:
            if self._stop_requested.is_set():
                raise BringUpCancelled("stop() was called") from error
            with self._lock:
                self._latch(f"recovery failed: {error}")
            self._report(DiagnosticLevel.ERROR, error.winch, str(error))
            raise
        with self._lock:
            self._check_cancel()
            if self._latched_reason:
                raise BridgeError(f"recover(): a new fault arrived meanwhile: {self._latched_reason}")
            self._phase = BridgePhase.RUNNING
            self._accepting = True
            self._input_fault_time = time.monotonic()    # commands must be newer than this
            self._input_fault_reason = ""
            self._report(DiagnosticLevel.OK, None, "recovered: every drive OPERATION ENABLED; "
                         "holding safe pretension until fresh commands arrive")

    def stop(self) -> None:
        """Shut every drive down (controlword shutdown -> READY TO SWITCH ON), stop the drives'
        watch on the bridge, NMT pre-operational, stop SYNC. Safe in any phase, any number of
        times. The bus is the caller's: it is left open.

        Called while start() or recover() runs in another thread, it wins: they give up before
        their next step or wait (raising BringUpCancelled), this waits until they have (at
        most one SDO or NMT step, bounded by the SDO and transition timeouts) and then shuts
        down; when it returns, nothing of the bring-up runs on."""
        with self._lock:
            if self._phase in (BridgePhase.IDLE, BridgePhase.STOPPED):
                return
            self._stop_requested.set()
            self._changed.notify_all()
            limit = self.config.sdo_timeout + self.config.transition_timeout + 1.0
            if not self.wait_until(lambda: self._bringing_up == 0, limit):
                logger.warning("stop(): bring-up still busy after %.1f s; shutting down", limit)
            if self._phase in (BridgePhase.IDLE, BridgePhase.STOPPED):
                return   # a failed bring-up shut down already
        self._shutdown(reason="stopped")

    def add_diagnostics_callback(self, callback: Callable[[DiagnosticEvent], None]) -> None:
        """Call ``callback(event)`` for every diagnostic event, from the thread that raised it
        (cycle thread, CAN notifier, or caller), with the bridge lock held: keep it short and
        do not wait on other threads in it (e.g. append to a list for a ROS timer)."""
        self._diagnostics_callbacks.append(callback)

    def drain_diagnostics(self) -> list[DiagnosticEvent]:
        """The events since the previous drain (at most the last 1000), the first report of
        every latched fault since then first (it survives any flood of other events)."""
        with self._lock:
            latched = list(self._undrained_latched)
            kept = {id(event) for event in latched}
            events = latched + [event for event in self._undrained if id(event) not in kept]
            self._undrained.clear()
            self._undrained_latched.clear()
            return events

    @property
    def diagnostics(self) -> tuple[DiagnosticEvent, ...]:
        """The last 1000 events, after the first report of every latched fault that has
        already left them."""
        with self._lock:
            recent = {id(event) for event in self._events}
            return tuple([event for event in self._latched_reports if id(event) not in recent]
                         + list(self._events))

    @property
    def latched_faults(self) -> tuple[DiagnosticEvent, ...]:
        """The first report of each fault latched since start() or recover(), oldest first."""
        with self._lock:
            return tuple(self._latched_reports)

    def add_cycle_callback(self, callback: Callable[[int], None]) -> None:
        """Call ``callback(cycle_index)`` in the cycle thread right after each SYNC is sent
        (without the lock). A command given there is sent with the next cycle."""
        self._cycle_callbacks.append(callback)

    def wait_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Wait until ``predicate()`` holds, re-checked on every cycle, TPDO and event;
        False on timeout."""
        return wait_until(self._changed, predicate, timeout)

    def __enter__(self) -> CanopenBridge:
        return self

    def __exit__(self, *exc_info) -> None:
        self.stop()

    # ================================================================ bring-up
    def _reset_session(self) -> None:
        for link in self._links.values():
            link.reset_runtime()
        for drive in self._drives.values():
            drive.reset_runtime()
        self._cycle_count = 0
        self._overruns = 0
        self._supervising = False
        self._accepting = False
        self._latched_reason = ""
        self._input_fault_reason = ""
        self._input_fault_time = -math.inf
        self._following = False
        self._bus_error = ""
        self._stop_cycle.clear()
        self._latched_reports.clear()
        self._rejected_frames = 0
        self._implausible_samples = 0
        self._limited_commands = 0

    def _cancel_reason(self) -> str:
        """Why a bring-up step must not start now ("" when it may)."""
        return "stop() was called" if self._stop_requested.is_set() else ""

    def _check_cancel(self) -> None:
        reason = self._cancel_reason()
        if reason:
            raise BringUpCancelled(reason)

    def _bring_up_wait(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """wait_until() for a bring-up step: gives up at once (BringUpCancelled) on stop()."""
        reached = self.wait_until(lambda: predicate() or self._stop_requested.is_set(), timeout)
        self._check_cancel()
        return reached

    def _configure(self, link: NodeLink) -> None:
        """The SDO part of a node's bring-up; the cycle leaves its RPDO alone meanwhile."""
        drive = self._drives.get(link.config.drive_of) if link.config.drive_of else None
        if drive is not None:
            with self._lock:
                drive.outputs_ready = False
        for warning in link.configure(self.config, self.config.winches):
            self._report(DiagnosticLevel.WARN, link.config.drive_of, warning)
        with self._lock:
            for cob_id, (length, what) in link.transmit_frame_lengths().items():
                self._frame_rules[cob_id] = (length, what)
            for cob_id, what in link.receive_cob_ids().items():
                self._frame_rules[cob_id] = (None, f"{what}, sent by this bridge only")
            if drive is not None:
                drive.outputs_ready = True

    def _prepare_outputs(self, drive: WinchDrive) -> None:
        """Before any PDO: send what keeps the drive as it is, target = its actual position.
        Position and drum angle read here are the first plausible references: every TPDO,
        the first included, is judged against them."""
        link = drive.link
        counts = link.sdo_read(cia402.POSITION_ACTUAL, 0, "position actual value")
        word = link.sdo_read(cia402.STATUSWORD, 0, "statusword")
        state = cia402.state_from_statusword(word)
        source = drive.config.drum_angle
        drum = source.to_si(drive.drum_link.sdo_read(source.index, source.subindex,
                                                     "drum angle"))
        if not math.isfinite(drum):
            raise BringUpError(drive.name, source.node_id, "read drum angle",
                               f"{source.label} reads {drum} rad")
        holding = {
            cia402.Cia402State.READY_TO_SWITCH_ON: cia402.CW_SHUTDOWN,
            cia402.Cia402State.SWITCHED_ON: cia402.CW_SWITCH_ON,
            cia402.Cia402State.OPERATION_ENABLED: cia402.CW_ENABLE_OPERATION,
            cia402.Cia402State.QUICK_STOP_ACTIVE: cia402.CW_QUICK_STOP,
        }
        with self._lock:
            drive.target_counts = int(counts)
            drive.shaft_reference = int(counts)
            drive.shaft_reference_time = drive.drum_reference_time = time.monotonic()
            drive.shaft_reference_sync = drive.drum_reference_sync = self._syncs_sent
            drive.drum_reference = drum
            drive.controlword = holding.get(state, cia402.CW_DISABLE_VOLTAGE)

    def _start_nodes(self, links: list[NodeLink]) -> None:
        """NMT start, confirmed by a heartbeat in OPERATIONAL, then the first TPDOs."""
        started = time.monotonic()
        for link in links:
            with self._lock:
                link.forget_feedback()
                link.heartbeat_state = None
            link.send_nmt("OPERATIONAL")
        timeout = self.config.transition_timeout + 2.0 * self.config.heartbeat_period
        self._bring_up_wait(lambda: all(link.heartbeat_state == NMT_OPERATIONAL
                                    and (link.heartbeat_time or 0.0) >= started
                                    for link in links), timeout)
        for link in links:
            if link.heartbeat_state != NMT_OPERATIONAL:
                raise BringUpError(link.config.drive_of, link.node_id, "NMT start",
                                   f"no heartbeat reporting OPERATIONAL within {timeout:.3g} s "
                                   f"(last: {link.nmt_state_name})")
            link.started = True
        wanted: list[tuple[NodeLink, tuple[int, int], str]] = []
        for drive in self._drives.values():
            for link, key, what in (
                    (drive.link, (cia402.STATUSWORD, 0), "statusword and position actual"),
                    (drive.drum_link, (drive.config.drum_angle.index,
                                       drive.config.drum_angle.subindex), "drum angle"),
                    (drive.force_link, (drive.config.force.index, drive.config.force.subindex),
                     "force")):
                if link in links:
                    wanted.append((link, key, what))
        self._bring_up_wait(lambda: all(key in link.values for link, key, _ in wanted),
                            self.config.transition_timeout)
        for link, key, what in wanted:
            if key not in link.values:
                raise BringUpError(link.config.drive_of, link.node_id, "first TPDO",
                                   f"no TPDO with the {what} (0x{key[0]:04X}:{key[1]:02X}) "
                                   f"within {self.config.transition_timeout} s of NMT start")

    def _enable(self, drive: WinchDrive) -> None:
        """CiA 402 state machine to OPERATION ENABLED, each transition within the timeout."""
        timeout = self.config.transition_timeout
        statusword_key = (cia402.STATUSWORD, 0)
        with self._lock:
            drive.supervised = False
            asked = time.monotonic()
        # Decide from a statusword sent after this call, never from an old TPDO.
        if not self._bring_up_wait(lambda: drive.link.value_time.get(statusword_key, -math.inf)
                                   > asked, timeout):
            raise BringUpError(drive.name, drive.link.node_id, "read statusword",
                               f"no TPDO with the statusword within {timeout} s")
        for _ in range(_MAX_TRANSITIONS):
            state = drive.cia402_state
            if state is cia402.Cia402State.OPERATION_ENABLED:
                with self._lock:
                    drive.enabled = True
                    drive.supervised = True
                    drive.controlword = cia402.CW_ENABLE_OPERATION
                return
            try:
                transition = cia402.next_transition(state)
            except ValueError:
                raise BringUpError(drive.name, drive.link.node_id, "decode statusword",
                                   f"statusword 0x{drive.statusword or 0:04X} is no CiA 402 "
                                   "state") from None
            if transition.controlword == cia402.CW_FAULT_RESET:
                with self._lock:
                    drive.controlword = cia402.CW_DISABLE_VOLTAGE    # bit 7 low first: an edge
                self._wait_cycles(2)
            with self._lock:
                drive.controlword = transition.controlword
            target = transition.target
            # Done when the target is reached; given up early when the drive faults on the way.
            self._bring_up_wait(lambda: drive.cia402_state is target
                                or (drive.cia402_state.is_fault and not state.is_fault
                                    and not target.is_fault), timeout)
            reached = drive.cia402_state
            if reached is not target:
                emcy = drive.link.last_emcy
                detail = (f"{state.label} -> {target.label} (transition {transition.number}) "
                          f"not reached within {timeout} s: drive reports {reached.label}, "
                          f"statusword 0x{drive.statusword or 0:04X}")
                if reached.is_fault and emcy is not None:
                    detail += f", last EMCY 0x{emcy.code:04X} ({emcy.get_desc()})"
                raise BringUpError(drive.name, drive.link.node_id, transition.step, detail)
        raise BringUpError(drive.name, drive.link.node_id, "CiA 402 state machine",
                           f"no OPERATION ENABLED after {_MAX_TRANSITIONS} transitions")

    def _wait_cycles(self, cycles: int) -> None:
        with self._lock:
            target = self._cycle_count + cycles
        self._bring_up_wait(lambda: self._cycle_count >= target,
                            cycles * self.config.sync_period * 20.0 + 0.5)

    # ================================================================ shutdown
    def _shutdown(self, reason: str) -> None:
        with self._lock:
            self._supervising = False
            self._accepting = False
            bus_ok = not self._bus_error and self._cycle_thread is not None
            enabled = [drive for drive in self._drives.values()
                       if drive.cia402_state in (cia402.Cia402State.OPERATION_ENABLED,
                                                 cia402.Cia402State.QUICK_STOP_ACTIVE,
                                                 cia402.Cia402State.SWITCHED_ON)]
            for drive in enabled:
                drive.enabled = False
                drive.controlword = cia402.CW_SHUTDOWN
        if bus_ok:
            for drive in enabled:
                if not self.wait_until(lambda d=drive: d.cia402_state in (
                        cia402.Cia402State.READY_TO_SWITCH_ON,
                        cia402.Cia402State.SWITCH_ON_DISABLED) or d.cia402_state.is_fault,
                        self.config.transition_timeout):
                    self._report(DiagnosticLevel.WARN, drive.name,
                                 f"shutdown: drive still {drive.cia402_state.label}")
        for link in self._links.values():
            if not bus_ok:
                break
            try:
                if 0x1016 in link.dictionary and self.config.drive_heartbeat_timeout > 0.0:
                    link.sdo_write(0x1016, 1, 0, "consumer heartbeat time off",
                                   cancellable=False)
                link.send_nmt("PRE-OPERATIONAL", cancellable=False)
            except BringUpError as error:
                self._report(DiagnosticLevel.WARN, link.config.drive_of, f"shutdown: {error}")
        self._stop_cycle.set()
        thread = self._cycle_thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        self._cycle_thread = None
        notifier = self._network.notifier
        if notifier is not None:
            notifier.stop(timeout=2.0)
            self._network.notifier = None
        with self._lock:
            self._phase = BridgePhase.STOPPED
            self._following = False
            self._flush_repeats(time.monotonic(), everything=True)
            self._report(DiagnosticLevel.OK if reason == "stopped" else DiagnosticLevel.WARN,
                         None, f"bridge {reason}: SYNC stopped")

    # ================================================================ the cycle
    def _start_cycle_thread(self) -> None:
        self._stop_cycle.clear()
        self._cycle_thread = threading.Thread(target=self._run_cycles, daemon=True,
                                              name="canopen-bridge-cycle")
        self._cycle_thread.start()

    def _run_cycles(self) -> None:
        period = self.config.sync_period
        heartbeat_every = (max(1, int(round(self.config.master_heartbeat_period / period)))
                           if self.config.master_heartbeat_period > 0.0 else 0)
        next_time = time.monotonic()
        while not self._stop_cycle.is_set():
            try:
                index = self._cycle_once(heartbeat_every)
            except Exception as error:   # never let the cycle die: report and go on
                index = self._cycle_count
                self._internal_error(error)
            for callback in list(self._cycle_callbacks):
                try:
                    callback(index)
                except Exception as error:
                    self._internal_error(error)
            next_time += period
            delay = next_time - time.monotonic()
            if delay < -period:
                with self._lock:
                    self._overruns += 1
                if delay < -5.0 * period:
                    next_time = time.monotonic()
            if delay > 0.0:
                self._stop_cycle.wait(delay)

    def _cycle_once(self, heartbeat_every: int) -> int:
        now = time.monotonic()
        with self._lock:
            if self._supervising:
                self._supervise(now)
            following = self._update_following(now)
            sending: list[tuple[int, bytes]] = []
            for drive in self._drives.values():
                self._compute_output(drive, following)
                try:
                    frame = drive.output_frame()
                except RuntimeError as error:
                    self._internal_error(error)
                    continue
                if frame is not None:
                    sending.append(frame)
            self._flush_repeats(now)
            index = self._cycle_count
            # Counted before it is sent: a TPDO answering this SYNC is in the new interval.
            self._syncs_sent += 1
            heartbeat_due = heartbeat_every and index % heartbeat_every == 0
        try:
            for cob_id, data in sending:
                self._network.send_message(cob_id, data)
            self._network.sync.transmit()
            if heartbeat_due:
                self._network.send_message(0x700 + self.config.master_node_id, [NMT_OPERATIONAL])
        except (can.CanError, RuntimeError) as error:
            self._bus_failure("transmit failed", error)
        else:
            if self._bus_error.startswith("transmit"):
                with self._lock:
                    self._bus_error = ""
                    self._report(DiagnosticLevel.WARN, None,
                                 "bus transmit works again; faults stay latched until recover()")
        with self._lock:
            self._cycle_count += 1
            self._changed.notify_all()
        return index

    def _update_following(self, now: float) -> bool:
        """Whether every winch follows its command this cycle (else: safe pretension)."""
        running = (self._phase is BridgePhase.RUNNING and self._accepting
                   and not self._latched_reason)
        following = running and self._following_possible(now)
        if running and self._following and not following and not self._input_fault_reason:
            stale = [drive.name for drive in self._drives.values()
                     if drive.command_time is None
                     or now - drive.command_time > self.config.command_timeout]
            self._input_fault(f"stale command for {', '.join(stale)}: none for more than "
                              f"{self.config.command_timeout} s", now)
        if following and not self._following:
            self._input_fault_reason = ""
            self._report(DiagnosticLevel.OK, None, "following commands on every winch")
        self._following = following
        for drive in self._drives.values():
            drive.holding_safe = not following
        return following

    def _following_possible(self, now: float) -> bool:
        if (self._phase is not BridgePhase.RUNNING or not self._accepting
                or self._latched_reason):
            return False
        for drive in self._drives.values():
            if (drive.command_time is None or drive.command_time <= self._input_fault_time
                    or now - drive.command_time > self.config.command_timeout
                    or not drive.enabled):
                return False
        return True

    def _compute_output(self, drive: WinchDrive, following: bool) -> None:
        """This cycle's target of one drive, bounded whatever the feedback says (module
        docstring): the desired target is clamped into the force window at the last plausible
        drum angle (J-3 eq. (5), static term), and the target moves towards it from the last
        target sent by at most one rate-limited step."""
        last = drive.target_counts
        if last is None:
            return   # nothing is sent before position and drum were read (_prepare_outputs)
        config = drive.config
        period = self.config.sync_period
        drum = drive.drum_reference
        window = config.target_window_counts(drum)
        step = config.counts_step(config.max_speed, period)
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
                self._limited_commands += 1
                self._report(DiagnosticLevel.WARN, drive.name,
                             f"command of {drive.name} limited: its target moves at most "
                             f"{config.max_speed:g} rad/s and stays in the force window "
                             f"[{config.force_min:g}, {config.force_max:g}] N at the drum angle")
            desired = clamped
        else:
            desired = min(max(config.counts_from_shaft_angle(config.safe_shaft_angle(drum)),
                              window[0]), window[1])
            step = config.counts_step(self.config.safe_ramp_speed, period)
        desired = min(max(desired, _INT32_MIN), _INT32_MAX)   # 0x607A is an INTEGER32
        drive.target_counts = last + min(step, max(-step, desired - last))

    # ================================================================ supervision
    def _supervise(self, now: float) -> None:
        config = self.config
        for link in self._links.values():
            if (link.started and not link.heartbeat_lost and link.heartbeat_time is not None
                    and now - link.heartbeat_time > config.heartbeat_timeout):
                link.heartbeat_lost = True
                age = now - link.heartbeat_time
                for name in self._winches_of_node[link.node_id]:
                    self._fault(name, f"heartbeat {link.node_id}",
                                f"lost heartbeat of {link.label}: none for {age:.3f} s "
                                f"(timeout {config.heartbeat_timeout} s)")
        for drive in self._drives.values():
            stale = [(age, what) for age, what in (
                (drive.feedback_age(now), f"statusword/position of node {drive.link.node_id}"),
                (drive.drum_age(now), f"drum angle {drive.config.drum_angle.label}"),
                (drive.force_age(now), f"force {drive.config.force.label}"))
                if config.feedback_timeout < age < math.inf]
            if stale:
                oldest = max(age for age, _ in stale)
                names = ", ".join(what for _, what in stale)
                self._fault(drive.name, f"stale {names}",
                            f"stale feedback: no TPDO with {names} for {oldest:.3f} s "
                            f"(timeout {config.feedback_timeout} s)")

    def _fault(self, winch: str, kind: str, message: str, code: int | None = None) -> None:
        """A latched fault of one winch: reported once per kind, every winch to safe pretension."""
        drive = self._drives[winch]
        if kind in drive.fault_kinds:
            return
        drive.fault_kinds.add(kind)
        if not drive.fault:
            drive.fault = message
        event = self._report(DiagnosticLevel.ERROR, winch, message, code, repeatable=False)
        if len(self._latched_reports) < _MAX_LATCHED_REPORTS:
            self._latched_reports.append(event)
            self._undrained_latched.append(event)
        self._latch(f"{winch}: {message}")

    def _stop_following(self) -> None:
        """Safe pretension from the next cycle on (the cycle recomputes it every period)."""
        self._following = False
        for drive in self._drives.values():
            drive.holding_safe = True

    def _latch(self, reason: str) -> None:
        self._accepting = False
        self._stop_following()
        if self._latched_reason:
            return
        self._latched_reason = reason
        targets = []
        for drive in self._drives.values():
            drum = drive.drum_reference
            if math.isfinite(drum):
                targets.append(f"{drive.name} -> {drive.config.safe_shaft_angle(drum):.4f} rad")
        self._report(DiagnosticLevel.WARN, None,
                     f"safe pretension on every winch ({reason}); commands refused until "
                     f"recover(); {', '.join(targets)}")
        self._changed.notify_all()

    def _input_fault(self, reason: str, now: float) -> None:
        """Bad or stale input: safe pretension until every winch has a newer, fresh command."""
        self._input_fault_reason = reason
        self._input_fault_time = now
        self._stop_following()
        self._report(DiagnosticLevel.ERROR if "rejected" in reason else DiagnosticLevel.WARN,
                     None, f"{reason}; safe pretension on every winch until fresh commands")

    def _bus_failure(self, what: str, error: Exception) -> None:
        with self._lock:
            if self._bus_error:
                return
            self._bus_error = f"{what}: {type(error).__name__}: {error}"
            self._report(DiagnosticLevel.ERROR, None, f"bus error: {self._bus_error}")
            if self._phase in (BridgePhase.RUNNING, BridgePhase.HALTED, BridgePhase.STARTING):
                self._latch(f"bus error: {self._bus_error}")

    def _receive_ok(self) -> None:
        if self._bus_error.startswith("receive"):
            with self._lock:
                if self._bus_error.startswith("receive"):
                    self._bus_error = ""
                    self._report(DiagnosticLevel.WARN, None,
                                 "bus receive works again; faults stay latched until recover()")

    def _error_frame(self, msg: can.Message) -> None:
        with self._lock:
            self._error_frames += 1
            if self._error_frames == 1 or self._error_frames % 1000 == 0:
                self._report(DiagnosticLevel.WARN, None,
                             f"CAN error frame received (id 0x{msg.arbitration_id:X}, "
                             f"data {bytes(msg.data).hex()}); {self._error_frames} so far")

    def _internal_error(self, error: Exception) -> None:
        text = f"{type(error).__name__}: {error}"
        with self._lock:
            if text in self._internal_errors:
                return
            self._internal_errors.add(text)
            logger.exception("canopen bridge cycle error")
            self._report(DiagnosticLevel.ERROR, None, f"internal error in the CAN cycle: {text}")

    # ================================================================ CAN callbacks
    def _on_heartbeat(self, link: NodeLink, state: int) -> None:
        with self._lock:
            if link.heartbeat_lost and self._supervising:
                self._report(DiagnosticLevel.WARN, link.config.drive_of,
                             f"heartbeat of {link.label} back ({link.nmt_state_name}); "
                             "recover() to resume")
            if self._supervising and link.started and state != NMT_OPERATIONAL:
                what = "rebooted (boot-up message)" if state == 0 else \
                    f"left OPERATIONAL: now {link.nmt_state_name}"
                link.started = False
                for name in self._winches_of_node[link.node_id]:
                    self._fault(name, f"nmt {link.node_id}", f"{link.label} {what}")
            self._changed.notify_all()

    def _on_emcy(self, link: NodeLink, error: EmcyError) -> None:
        with self._lock:
            if error.code & 0xFF00 == 0:
                self._report(DiagnosticLevel.OK, link.config.drive_of,
                             f"EMCY error reset from {link.label}", error.code)
                self._changed.notify_all()
                return
            message = (f"EMCY 0x{error.code:04X} ({error.get_desc()}) from {link.label}, "
                       f"error register 0x{error.register:02X}")
            if self._phase is BridgePhase.IDLE or self._phase is BridgePhase.STOPPED:
                self._report(DiagnosticLevel.ERROR, link.config.drive_of, message, error.code)
            else:
                for name in self._winches_of_node[link.node_id]:
                    self._fault(name, f"emcy 0x{error.code:04X} {link.node_id}", message,
                                error.code)
            self._changed.notify_all()

    def _on_tpdo(self, link: NodeLink, pdo_map: PdoMap, keys: frozenset, now: float) -> None:
        with self._lock:
            for name in self._winches_of_node[link.node_id]:
                self._check_plausible(self._drives[name], link, keys, now)
            name = link.config.drive_of
            drive = self._drives[name] if name is not None else None
            if drive is not None and self._supervising and drive.supervised:
                state = drive.cia402_state
                if state.is_fault:
                    drive.enabled = False
                    self._fault(name, "cia402",
                                f"drive in {state.label} (statusword 0x{drive.statusword:04X})")
                elif (drive.enabled and self._phase is BridgePhase.RUNNING
                      and state is not cia402.Cia402State.OPERATION_ENABLED):
                    drive.enabled = False
                    self._fault(name, "cia402", f"drive left OPERATION ENABLED: now {state.label}"
                                                f" (statusword 0x{drive.statusword:04X})")
            self._changed.notify_all()

    def _check_plausible(self, drive: WinchDrive, link: NodeLink, keys: frozenset,
                         now: float) -> None:
        """Shaft position and drum angle of one TPDO against the last plausible ones: none
        may have moved further than max_speed allows since (at least one SYNC period, at most
        the feedback timeout). All plausible: they become the reference; else the reference
        stays, the fault is latched (module docstring). The first references are read by
        SDO at bring-up (_prepare_outputs); a TPDO before that is not judged and not taken."""
        if drive.shaft_reference is None:
            return
        config = drive.config
        # (signal, value, reference, reference time, resolution, rad per unit, unit -> rad,
        #  SYNC interval of the reference)
        samples = []
        if link is drive.link and (cia402.POSITION_ACTUAL, 0) in keys:
            samples.append(("shaft angle", drive.position_counts, drive.shaft_reference,
                            drive.shaft_reference_time, 2, abs(config.position_scale),
                            config.shaft_angle_from_counts, drive.shaft_reference_sync))
        source = config.drum_angle
        if link is drive.drum_link and (source.index, source.subindex) in keys:
            raw = drive.drum_link.values.get((source.index, source.subindex))
            samples.append(("drum angle", source.to_si(raw), drive.drum_reference,
                            drive.drum_reference_time, 2.0 * abs(source.scale), 1.0, float,
                            drive.drum_reference_sync))
        refused = {}
        repeated = []
        for signal, value, reference, since, resolution, scale, to_rad, reference_sync in samples:
            elapsed = min(max(now - since, self.config.sync_period), self.config.feedback_timeout)
            reach = config.max_speed * elapsed / scale + resolution
            if not math.isfinite(value) or abs(value - reference) > reach:
                refused[signal] = (f"{to_rad(value):.6g} rad, {abs(value - reference) * scale:.4g}"
                                   f" rad from the last plausible {to_rad(reference):.6g} rad, "
                                   f"more than {config.max_speed:g} rad/s allows in "
                                   f"{elapsed * 1e3:.1f} ms")
            elif reference_sync == self._syncs_sent and abs(value - reference) > resolution:
                # A second sample of this signal within one SYNC interval that moved: a drive
                # answers each SYNC once, so motion credit is given once per SYNC (a burst of
                # plausible-looking frames cannot walk the reference faster than max_speed).
                repeated.append(signal)
        if not refused and repeated:
            self._rejected_frames += 1
            self._report(DiagnosticLevel.WARN, drive.name,
                         f"{' and '.join(repeated)} of {drive.name} sampled twice in one SYNC "
                         f"interval: the later sample dropped")
            return
        if not refused:
            for signal, value, *_rest in samples:
                if signal == "shaft angle":
                    drive.shaft_reference, drive.shaft_reference_time = int(value), now
                    drive.shaft_reference_sync = self._syncs_sent
                else:
                    drive.drum_reference, drive.drum_reference_time = float(value), now
                    drive.drum_reference_sync = self._syncs_sent
                drive.implausible.pop(signal, None)
            return
        self._implausible_samples += 1
        drive.implausible.update(refused)
        for signal, why in refused.items():
            self._report(DiagnosticLevel.WARN, drive.name,
                         f"implausible {signal} of {drive.name} refused (faster than "
                         f"{config.max_speed:g} rad/s)")
            if self._phase in (BridgePhase.STARTING, BridgePhase.RUNNING, BridgePhase.HALTED):
                self._fault(drive.name, f"implausible {signal}",
                            f"feedback fault: implausible {signal} {why} ({link.label})")

    def _screen(self, msg: can.Message) -> bool:
        """Whether a received frame may reach the CANopen library: the data length its COB-ID
        carries, and not a COB-ID that only this bridge sends. Rejections are counted."""
        rule = self._frame_rules.get(msg.arbitration_id)
        if rule is None:
            return True
        length, what = rule
        if length is not None and msg.dlc == length and len(msg.data) == length:
            return True
        with self._lock:
            self._rejected_frames += 1
            if length is None:
                problem = f"frame received on COB-ID 0x{msg.arbitration_id:03X} ({what})"
            else:
                problem = (f"{len(msg.data)}-byte frame on COB-ID 0x{msg.arbitration_id:03X} "
                           f"({what}: {length} bytes)")
            self._report(DiagnosticLevel.WARN, None, f"rejected {problem}")
        return False

    def _frame_failed(self, msg: can.Message, error: Exception) -> None:
        with self._lock:
            self._rejected_frames += 1
            self._report(DiagnosticLevel.WARN, None,
                         f"frame on COB-ID 0x{msg.arbitration_id:03X} not handled: "
                         f"{type(error).__name__}: {error}")

    def _on_bad_tpdo(self, link: NodeLink, pdo_map: PdoMap, error: Exception) -> None:
        with self._lock:
            self._rejected_frames += 1
            self._report(DiagnosticLevel.WARN, link.config.drive_of,
                         f"rejected TPDO 0x{pdo_map.cob_id:03X} of {link.label}: does not "
                         f"decode ({type(error).__name__})")

    # ================================================================ reporting
    def _report(self, level: DiagnosticLevel, winch: str | None, message: str,
                code: int | None = None, *, repeatable: bool = True,
                count: int = 1) -> DiagnosticEvent:
        """Report one event; an identical one reported within _REPEAT_WINDOW is only counted
        (reported later by _flush_repeats). The event (or the one it repeats) is returned."""
        now = time.monotonic()
        with self._lock:
            key = (level, winch, message, code)
            if repeatable:
                seen = self._repeats.get(key)
                if seen is not None and now - seen[0] < _REPEAT_WINDOW:
                    seen[1] += 1
                    return seen[2]
            event = DiagnosticEvent(level=level, winch=winch, message=message,
                                    stamp=time.time(), code=code, count=count)
            if repeatable:
                if len(self._repeats) >= _MAX_REPEAT_KEYS:
                    self._flush_repeats(now, everything=True)
                self._repeats[key] = [now, 0, event]
            self._publish(event)
            return event

    def _flush_repeats(self, now: float, everything: bool = False) -> None:
        """Report the repeats of every event whose window is over, once, with their number
        (looked at every tenth of the window)."""
        with self._lock:
            if not everything and now < self._next_repeat_flush:
                return
            self._next_repeat_flush = now + 0.1 * _REPEAT_WINDOW
            for key, (since, repeats, event) in list(self._repeats.items()):
                if not everything and now - since < _REPEAT_WINDOW:
                    continue
                del self._repeats[key]
                if repeats:
                    summary = DiagnosticEvent(
                        level=event.level, winch=event.winch,
                        message=f"{key[2]} (repeated {repeats} times in {now - since:.1f} s)",
                        stamp=time.time(), code=event.code, count=repeats)
                    if not everything:   # its next repeats are counted from the summary on
                        self._repeats[key] = [now, 0, summary]
                    self._publish(summary)

    def _publish(self, event: DiagnosticEvent) -> None:
        level, winch, message = event.level, event.winch, event.message
        with self._lock:
            self._events.append(event)
            self._undrained.append(event)
            logger.log({DiagnosticLevel.OK: logging.INFO, DiagnosticLevel.WARN: logging.WARNING}
                       .get(level, logging.ERROR), "%s%s", f"[{winch}] " if winch else "", message)
            for callback in list(self._diagnostics_callbacks):
                try:
                    callback(event)
                except Exception:   # a broken callback must not break the bridge
                    logger.exception("diagnostics callback failed")
            self._changed.notify_all()
