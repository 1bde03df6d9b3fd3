"""What the bus brings: the bridge's receiver and the CANopen callbacks (part of
:class:`~.bridge.CanopenBridge`).

:class:`BusListener` is the only receiver of the bridge's bus: error frames and receive errors
are reported, every frame is screened (its length for its COB-ID, never a COB-ID only the
bridge sends) before the CANopen library sees it. The callbacks of the library turn
heartbeats, EMCY and TPDOs into latched faults of the winches of their node; every TPDO's
shaft and drum samples are judged by the policy
(:meth:`.policy.SafePretensionPolicy.check_feedback`).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import can
from canopen.emcy import EmcyError
from canopen.pdo import PdoMap

from . import cia402
from .diagnostics import DiagnosticLevel
from .drive import NMT_OPERATIONAL, NodeLink, WinchDrive
from .status import BridgePhase

if TYPE_CHECKING:
    from .bridge import CanopenBridge

__all__ = ["BusListener", "CanCallbacks"]

#: Data length of the frames of a node's CANopen services (CiA 301), by COB-ID base.
SERVICE_LENGTHS = ((0x700, 1, "heartbeat"), (0x080, 8, "EMCY"), (0x580, 8, "SDO response"))
NMT_LENGTH = 2


class BusListener(can.Listener):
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



class CanCallbacks:
    """The CAN callbacks of :class:`~.bridge.CanopenBridge` (a part of it)."""

    def _bus_failure(self, what: str, error: Exception) -> None:
        with self._lock:
            if self._bus_error:
                return
            self._bus_error = f"{what}: {type(error).__name__}: {error}"
            self._log.report(DiagnosticLevel.ERROR, None, f"bus error: {self._bus_error}")
            if self._phase in (BridgePhase.RUNNING, BridgePhase.HALTED, BridgePhase.STARTING):
                self._latch(f"bus error: {self._bus_error}")

    def _receive_ok(self) -> None:
        if self._bus_error.startswith("receive"):
            with self._lock:
                if self._bus_error.startswith("receive"):
                    self._bus_error = ""
                    self._log.report(DiagnosticLevel.WARN, None,
                                 "bus receive works again; faults stay latched until recover()")

    def _error_frame(self, msg: can.Message) -> None:
        with self._lock:
            self._error_frames += 1
            if self._error_frames == 1 or self._error_frames % 1000 == 0:
                self._log.report(DiagnosticLevel.WARN, None,
                             f"CAN error frame received (id 0x{msg.arbitration_id:X}, "
                             f"data {bytes(msg.data).hex()}); {self._error_frames} so far")


    # ================================================================ CAN callbacks
    def _on_heartbeat(self, link: NodeLink, state: int) -> None:
        with self._lock:
            if link.heartbeat_lost and self._supervising:
                self._log.report(DiagnosticLevel.WARN, link.config.drive_of,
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
                self._log.report(DiagnosticLevel.OK, link.config.drive_of,
                             f"EMCY error reset from {link.label}", error.code)
                self._changed.notify_all()
                return
            message = (f"EMCY 0x{error.code:04X} ({error.get_desc()}) from {link.label}, "
                       f"error register 0x{error.register:02X}")
            if self._phase is BridgePhase.IDLE or self._phase is BridgePhase.STOPPED:
                self._log.report(DiagnosticLevel.ERROR, link.config.drive_of, message, error.code)
            else:
                for name in self._winches_of_node[link.node_id]:
                    self._fault(name, f"emcy 0x{error.code:04X} {link.node_id}", message,
                                error.code)
            self._changed.notify_all()

    def _on_tpdo(self, link: NodeLink, pdo_map: PdoMap, keys: frozenset, now: float) -> None:
        with self._lock:
            for name in self._winches_of_node[link.node_id]:
                self._check_plausible(self._drives[name], link, keys, now, pdo_map.timestamp)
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
                         now: float, frame_time: float | None) -> None:
        """The shaft position and drum angle of one TPDO, received at ``frame_time`` (its CAN
        frame's python-can stamp), judged by the policy against the last plausible ones
        (:meth:`.policy.SafePretensionPolicy.check_feedback`); a refused one is latched while
        the bridge is up. The first references are read by SDO at bring-up."""
        shaft = drum = None
        if link is drive.link and (cia402.POSITION_ACTUAL, 0) in keys:
            shaft = drive.position_counts
        source = drive.config.drum_angle
        if link is drive.drum_link and (source.index, source.subindex) in keys:
            drum = source.to_si(drive.drum_link.values.get((source.index, source.subindex)))
        if shaft is None and drum is None:
            return
        self._policy.check_feedback(
            drive, now, self._syncs_sent, shaft_counts=shaft, drum_angle=drum,
            frame_time=frame_time, source=link.label,
            latching=self._phase in (BridgePhase.STARTING, BridgePhase.RUNNING,
                                     BridgePhase.HALTED))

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
            self._log.report(DiagnosticLevel.WARN, None, f"rejected {problem}")
        return False

    def _frame_failed(self, msg: can.Message, error: Exception) -> None:
        with self._lock:
            self._rejected_frames += 1
            self._log.report(DiagnosticLevel.WARN, None,
                         f"frame on COB-ID 0x{msg.arbitration_id:03X} not handled: "
                         f"{type(error).__name__}: {error}")

    def _on_bad_tpdo(self, link: NodeLink, pdo_map: PdoMap, error: Exception) -> None:
        with self._lock:
            self._rejected_frames += 1
            self._log.report(DiagnosticLevel.WARN, link.config.drive_of,
                         f"rejected TPDO 0x{pdo_map.cob_id:03X} of {link.label}: does not "
                         f"decode ({type(error).__name__})")

