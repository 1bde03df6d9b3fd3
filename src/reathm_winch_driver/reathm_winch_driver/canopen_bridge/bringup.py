"""Bring-up, recovery and shutdown of the bridge's nodes and drives (part of
:class:`~.bridge.CanopenBridge`; the protocol is told in :mod:`.bridge`).

Per node, each step with its own :class:`~.errors.BringUpError`: the SDO configuration
(:meth:`.drive.NodeLink.configure`), the first plausible position and drum angle by SDO, NMT
start confirmed by heartbeat, the first TPDOs, then the CiA 402 state machine to OPERATION
ENABLED with ``can.transition_timeout`` on every transition. stop() wins: every step or wait
gives up (BringUpCancelled) once it is asked for.
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

from . import cia402
from .diagnostics import DiagnosticLevel
from .drive import NMT_OPERATIONAL, NodeLink, WinchDrive
from .errors import BridgeError, BringUpCancelled, BringUpError
from .status import BridgePhase

__all__ = ["BringUp"]

_MAX_TRANSITIONS = 8


class BringUp:
    """The bring-up steps of :class:`~.bridge.CanopenBridge` (a part of it: it works on the
    bridge's links, drives, lock, policy and diagnostics)."""

    def _reset_session(self) -> None:
        for link in self._links.values():
            link.reset_runtime()
        for drive in self._drives.values():
            drive.reset_runtime()
        self._cycle_count = 0
        self._overruns = 0
        self._supervising = False
        self._policy.reset()
        self._bus_error = ""
        self._stop_cycle.clear()
        self._log.clear_latched()
        self._rejected_frames = 0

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
            self._log.report(DiagnosticLevel.WARN, link.config.drive_of, warning)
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
            self._policy.start_from(drive, int(counts), drum, self._syncs_sent)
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


    def _recover(self) -> None:
        with self._lock:
            self._check_cancel()
            self._policy.clear_latch()
            self._log.clear_latched()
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
            self._log.report(DiagnosticLevel.ERROR, error.winch, str(error))
            raise
        with self._lock:
            self._check_cancel()
            if self._policy.latched_reason:
                raise BridgeError("recover(): a new fault arrived meanwhile: "
                                  f"{self._policy.latched_reason}")
            self._phase = BridgePhase.RUNNING
            self._policy.resume()    # commands must be newer than this
            self._log.report(DiagnosticLevel.OK, None, "recovered: every drive OPERATION "
                             "ENABLED; holding safe pretension until fresh commands arrive")


    # ================================================================ shutdown
    def _shutdown(self, reason: str) -> None:
        with self._lock:
            self._supervising = False
            self._policy.refuse()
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
                    self._log.report(DiagnosticLevel.WARN, drive.name,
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
                self._log.report(DiagnosticLevel.WARN, link.config.drive_of, f"shutdown: {error}")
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
            self._policy.stop()
            self._log.flush_repeats(time.monotonic(), everything=True)
            self._log.report(DiagnosticLevel.OK if reason == "stopped" else DiagnosticLevel.WARN,
                             None, f"bridge {reason}: SYNC stopped")

