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
  state changes and CiA 402 faults are handled as they arrive. A heartbeat or feedback
  silence is the time the cycle watched: a cycle that starts later than a quarter of the
  smaller timeout past its due time was held up itself (no SYNC went out, frames may have
  waited unread); that time is left out of the silences, up to one timeout each, and reported
  (:class:`reathm_common.watched_time.WatchedTime`).

The class is split by responsibility (the package docstring lists the modules): the façade
here, the bring-up (:mod:`.bringup`), the cycle thread (:mod:`.cycle`), the CAN callbacks
(:mod:`.callbacks`) and the policy below, :class:`.policy.SafePretensionPolicy`, which is pure.

Safe pretension. The bridge does not know the force-to-angle map the winch controller uses, so
it holds a cable at safe pretension with the feedforward law of J-3 eq. (7) with f_c the safe
pretension: theta_c = theta_w + f_safe / k_theta_r + theta_0
(:func:`reathm_winch_driver.feedforward.shaft_angle_for_force`), from the latest drum reading of
that winch (re-evaluated every cycle while the drum encoder is fresh, so the tension stays
put if the platform moves), reached from the last sent target with the spring deflection
theta_s - theta_w ramping at ``can.safe_ramp_speed`` (the force does not jump) while the target
follows the drum (so the force stays in the window however fast the drum turns: J-3 eq. (5)).
It is held on every winch when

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
* rate: a target moves at most ``max_speed`` x ``sync_period`` from the last target sent, in
  every mode (towards safe pretension the deflection moves at most ``safe_ramp_speed`` x
  ``sync_period`` on top of the drum's motion).

A target that starts outside the window (a slack cable at bring-up, where the first target is
the drive's own position so that enabling does not jump) only moves towards it. A drive that
the bridge had enabled and that reports another state (FAULT, QUICK STOP ACTIVE: it may not
act on the target, or may still) is sent a target that moves, rate-limited, towards its
plausible actual position clamped into the window, so that it resumes near where it is; while
the bridge brings a drive up, the target follows its plausible actual position (bumpless).

Plausible feedback. The first plausible shaft position and drum angle are read by SDO at
bring-up (a TPDO received before is ignored). A shaft position or drum angle that moved
further from the last plausible one than ``max_speed`` allows over the SYNC periods between
(at least one, at most ``can.feedback_timeout``'s; the count of SYNCs, or the time between
sending them when a SYNC went out late) is refused: the reference keeps the last plausible
value, the fault is latched ("implausible ... angle"), and recover() is refused while the
latest sample is still implausible. A TPDO's SYNC interval is the one its frame was received
in, by python-can's reception stamp against the send times of the SYNCs (recorded on the same
clock, ``time.time()``, right before each SYNC is sent), so answers processed late, when the
bridge's process is held up, keep their intervals; a frame without a usable stamp (none, or
one in another clock) counts in the interval it is processed in. A drive answers each SYNC
once, so motion credit is given once per SYNC interval: a second sample of a signal in one
interval that moved is dropped (counted in ``rejected_frames``) and moves the reference's
credit one SYNC back (it answered an earlier SYNC), never past the reference before it, so a
burst of plausible-looking frames cannot walk the reference faster than the drum could move.
A frame whose length is not what its COB-ID carries (TPDO: the mapped length; heartbeat 1,
EMCY 8, SDO response 8, NMT 2 bytes) and any frame on a COB-ID that only this bridge sends
(its RPDOs) is rejected before the CANopen library sees it, counted in
``status().rejected_frames`` and reported (WARN). 29-bit frames are not CANopen's: ignored.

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

import logging
import math
import socket
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

import can
import canopen

from reathm_common.waiting import wait_until
from reathm_common.watched_time import WatchedTime

from . import cia402
from .bringup import BringUp
from .callbacks import NMT_LENGTH, SERVICE_LENGTHS, BusListener, CanCallbacks
from .config import BridgeConfig, bridge_config_from_params, parse_socket_url
from .cycle import Cycle
from .diagnostics import DiagnosticEvent, DiagnosticLevel
from .drive import NodeLink, WinchDrive, WinchDriveState
from .errors import BridgeError, BridgeStateError, BringUpCancelled, BringUpError
from .policy import SafePretensionPolicy, is_feedback_fault
from .reporting import DiagnosticsLog
from .socketcand_batch import BatchedSocketcandBus
from .status import BridgePhase, BridgeStatus

__all__ = ["CanopenBridge", "BridgePhase", "BridgeStatus", "open_bus"]

logger = logging.getLogger(__name__)


def open_bus(params: Mapping[str, Any] | BridgeConfig) -> can.BusABC:
    """The python-can bus of ``can.interface``, ``can.channel`` and ``can.bitrate``.

    ``slcan``: python-can's slcan interface (Lawicel ASCII over a serial port, or over TCP
    with a ``socket://HOST:PORT`` channel, which python-can opens with pyserial's
    ``serial_for_url``), set to the bit rate and opened. ``socketcand``: python-can's
    socketcand interface to the daemon at ``can.socketcand.host``:``.port``, bus
    ``can.channel``, tuned for latency (TCP_NODELAY), a cycle's frames in one write
    (:class:`.socketcand_batch.BatchedSocketcandBus`). A TCP adapter that refuses the
    connection is retried with back-off, a line on the log each time, for
    ``can.connect_timeout`` s (its server may start after the bridge); then
    CanInitializationError naming the key."""
    config = params if isinstance(params, BridgeConfig) else bridge_config_from_params(params)
    if config.interface == "virtual":
        return can.Bus(interface="virtual", channel=config.channel)
    if config.interface == "socketcand":
        _wait_for_listener(config.socketcand_host, config.socketcand_port,
                           config.connect_timeout, "can.socketcand.port")
        try:
            return BatchedSocketcandBus(channel=config.channel, host=config.socketcand_host,
                                        port=config.socketcand_port, tcp_tune=True)
        except (can.CanError, OSError) as error:
            raise can.CanInitializationError(
                f"socketcand {config.socketcand_host}:{config.socketcand_port} bus "
                f"{config.channel} (can.channel): {error}") from None
    if config.interface != "slcan":
        return can.Bus(interface=config.interface, channel=config.channel,
                       bitrate=config.bitrate)
    if config.channel.startswith("socket://"):
        host, port = parse_socket_url(config.channel)
        _wait_for_listener(host, port, config.connect_timeout, "can.channel")
    try:
        return can.Bus(interface="slcan", channel=config.channel, bitrate=config.bitrate,
                       sleep_after_open=config.sleep_after_open)
    except can.CanError as error:
        raise can.CanInitializationError(
            f"slcan channel {config.channel} (can.channel) cannot be opened: {error}") from None


def _wait_for_listener(host: str, port: int, timeout: float, key: str) -> None:
    """Until a TCP connection to host:port is accepted (then closed again): retried with
    back-off (0.1 s doubling to 1 s), a warning each time, for ``timeout`` s; then
    CanInitializationError naming ``key``. python-can's own TCP interfaces do not wait
    (socketcand's spins on a refused connection for 10 s, logging every attempt)."""
    deadline = time.monotonic() + timeout
    delay = 0.1
    while True:
        try:
            with socket.create_connection((host, port), timeout=max(0.1, min(1.0, timeout))):
                return
        except OSError as error:
            left = deadline - time.monotonic()
            if left <= 0.0:
                raise can.CanInitializationError(
                    f"CAN adapter {host}:{port} ({key}) not reachable within {timeout:g} s: "
                    f"{error}") from None
            logger.warning("CAN adapter %s:%d not reachable (%s); retrying for %.1f s",
                           host, port, error, left)
            time.sleep(min(delay, left))   # back-off between connection attempts
            delay = min(2.0 * delay, 1.0)


class CanopenBridge(BringUp, Cycle, CanCallbacks):
    """The CANopen edge of one bus (see the module docstring).

    The public API is here; the bring-up steps (:mod:`.bringup`), the cycle thread
    (:mod:`.cycle`) and the CAN callbacks (:mod:`.callbacks`) are parts of this class working
    on its state under its lock; the safe pretension / latch / following policy and the target
    bounds are :class:`.policy.SafePretensionPolicy` (``_policy``), the diagnostics
    :class:`.reporting.DiagnosticsLog` (``_log``).
    """

    def __init__(self, bus: can.BusABC, config: Mapping[str, Any] | BridgeConfig):
        self.config = (config if isinstance(config, BridgeConfig)
                       else bridge_config_from_params(config))
        self._bus = bus
        self._bus_batch = getattr(bus, "batch", None)   # one write per cycle, where it can
        self._network = canopen.Network(bus)
        self._network.NOTIFIER_CYCLE = 0.05   # receive timeout: bounds how long stop() waits
        # Every frame passes the bridge's screening first (it forwards to the library).
        self._network.listeners = [BusListener(self)]
        self._lock = threading.RLock()
        self._changed = threading.Condition(self._lock)
        self._stop_requested = threading.Event()
        self._bringing_up = 0            # start() / recover() calls in progress
        self._links: dict[int, NodeLink] = {
            node.node_id: NodeLink(self._network, node,
                                   self.config.object_dictionaries[node.node_id],
                                   self.config.sdo_timeout, self._on_heartbeat, self._on_emcy,
                                   self._on_tpdo, self._on_bad_tpdo, self._cancel_reason)
            for node in self.config.nodes}
        # COB-ID -> (expected data length, None: never accepted; what it is)
        self._frame_rules: dict[int, tuple[int | None, str]] = {0: (NMT_LENGTH, "NMT command")}
        for link in self._links.values():
            for base, length, what in SERVICE_LENGTHS:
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
        self._log = DiagnosticsLog(self._changed, clock=time.monotonic)
        self._policy = SafePretensionPolicy(self.config, self._drives, report=self._log.report,
                                            fault=self._fault, clock=time.monotonic)
        self._rejected_frames = 0        # screened out or not decoding (the policy's own apart)
        self._cycle_callbacks: list[Callable[[int], None]] = []
        self._phase = BridgePhase.IDLE
        self._cycle_thread: threading.Thread | None = None
        self._stop_cycle = threading.Event()
        self._cycle_count = 0
        self._syncs_sent = 0            # SYNCs sent since construction (never reset)
        self._sync_sent_time: float | None = None   # monotonic, this cycle's SYNC (cycle.py)
        self._overruns = 0
        # The cycle's own hold-ups (cycle.py): a cycle late by a quarter of the smaller
        # timeout was held up, and the silences it judges leave that time out (reported).
        self._watched = WatchedTime(threshold=0.25 * min(self.config.heartbeat_timeout,
                                                         self.config.feedback_timeout),
                                    horizon=2.0 * max(self.config.heartbeat_timeout,
                                                      self.config.feedback_timeout))
        self._last_cycle_start = math.inf    # none yet: the first cycle is due at its slot
        self._supervising = False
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
                    self._policy.start_accepting()   # a bring-up fault stays latched
                    self._supervising = True
                    self._log.report(DiagnosticLevel.OK, None,
                                     f"{len(self._drives)} drives OPERATION ENABLED, SYNC every "
                                     f"{self.config.sync_period * 1000:.1f} ms; holding safe "
                                     "pretension until commands arrive")
            except BaseException as error:
                if self._stop_requested.is_set():   # stop() shuts down once we are out
                    if isinstance(error, BringUpCancelled):
                        raise
                    raise BringUpCancelled("stop() was called") from error
                if isinstance(error, BringUpError):
                    self._log.report(DiagnosticLevel.ERROR, error.winch, str(error))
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
        with self._lock:
            return self._policy.accept_commands(shaft_angles,
                                                self._phase is BridgePhase.RUNNING)

    def states(self) -> dict[str, WinchDriveState]:
        """The latest state of every winch (shaft, drum, force, CiA 402 state, fault, stamp)."""
        with self._lock:
            running = self._phase is BridgePhase.RUNNING
            return {name: drive.state(running) for name, drive in self._drives.items()}

    def status(self) -> BridgeStatus:
        with self._lock:
            running = self._phase is BridgePhase.RUNNING
            reason = self._policy.reason(self._phase.value, running)
            return BridgeStatus(phase=self._phase, following_commands=self._policy.following,
                                accepting_commands=self._policy.accepting,
                                safe_pretension_reason=reason, bus_error=self._bus_error,
                                cycles=self._cycle_count, overruns=self._overruns,
                                rejected_frames=(self._rejected_frames
                                                 + self._policy.dropped_samples),
                                implausible_samples=self._policy.implausible_samples,
                                limited_commands=self._policy.limited_commands,
                                stamped_samples=self._policy.stamped_samples,
                                feedback_fault=self._policy.feedback_fault_latched,
                                unstamped_samples=self._policy.unstamped_samples,
                                latched_faults=tuple(event.message
                                                     for event in self._log.latched))

    def halt(self) -> None:
        """The ~/halt service: every enabled drive to QUICK STOP ACTIVE (shaft held where it
        is), commands refused until recover()."""
        with self._lock:
            if self._phase is BridgePhase.HALTED:
                return
            if self._phase is not BridgePhase.RUNNING:
                raise BridgeStateError(f"halt(): the bridge is {self._phase.value}, not running")
            self._phase = BridgePhase.HALTED
            self._policy.refuse()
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
                self._log.report(DiagnosticLevel.ERROR, drive.name, str(error))
                raise error
        self._log.report(DiagnosticLevel.WARN, None,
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
                    self._log.report(DiagnosticLevel.ERROR, drive.name, str(error))
                    raise error
            self._bringing_up += 1
        try:
            self._recover()
        finally:
            with self._lock:
                self._bringing_up -= 1
                self._changed.notify_all()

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
        self._log.add_callback(callback)

    def drain_diagnostics(self) -> list[DiagnosticEvent]:
        """The events since the previous drain (at most the last 1000), the first report of
        every latched fault since then first (it survives any flood of other events)."""
        return self._log.drain()

    @property
    def diagnostics(self) -> tuple[DiagnosticEvent, ...]:
        """The last 1000 events, after the first report of every latched fault that has
        already left them."""
        return self._log.events

    @property
    def latched_faults(self) -> tuple[DiagnosticEvent, ...]:
        """The first report of each fault latched since start() or recover(), oldest first."""
        return self._log.latched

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

    # ================================================================ faults
    def _fault(self, winch: str, kind: str, message: str, code: int | None = None) -> None:
        """A latched fault of one winch: reported once per kind, every winch to safe pretension
        (a feedback fault, policy.is_feedback_fault, is reported as one in the status)."""
        drive = self._drives[winch]
        if kind in drive.fault_kinds:
            return
        drive.fault_kinds.add(kind)
        if not drive.fault:
            drive.fault = message
        self._log.keep_latched(self._log.report(DiagnosticLevel.ERROR, winch, message, code,
                                                repeatable=False))
        self._latch(f"{winch}: {message}", feedback=is_feedback_fault(kind))

    def _latch(self, reason: str, *, feedback: bool = False) -> None:
        """Safe pretension on every winch, commands refused until recover() (the policy's
        latch; ``feedback``: a feedback fault), and every waiter woken."""
        self._policy.latch(reason, feedback=feedback)
        self._changed.notify_all()
