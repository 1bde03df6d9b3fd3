"""One CANopen node of the bus (:class:`NodeLink`) and one winch drive on it (:class:`WinchDrive`).

A NodeLink wraps a ``canopen.RemoteNode``: its SDO client configures the node (heartbeat,
cycle period, mode of operation, PDO mapping: every step named in a :class:`BringUpError`),
its NMT master and heartbeat reception feed the bridge's heartbeat consumer, its EMCY consumer
reports faults, and its synchronous TPDOs bring the statusword, position actual and the
configured drum encoder and force objects. A WinchDrive holds what the bridge sends to one
CiA 402 drive (controlword and target position in RPDO 1) and what it last heard from it.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can
import canopen
from canopen.emcy import EmcyError
from canopen.nmt import NMT_STATES
from canopen.objectdictionary import ObjectDictionary
from canopen.pdo import PdoMap
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from . import cia402
from .config import BridgeConfig, NodeConfig, WinchConfig, plan_transmit_pdos, transmit_objects
from .errors import BringUpCancelled, BringUpError

__all__ = ["WinchDriveState", "NodeLink", "WinchDrive", "NMT_OPERATIONAL"]

NMT_OPERATIONAL = 0x05
_SYNCHRONOUS_EVERY_SYNC = 1   # PDO transmission type: synchronous, cyclic every SYNC


@dataclass(frozen=True)
class WinchDriveState:
    """What the bridge knows of one winch (the payload of /reathm/winch/<name>/state)."""

    name: str
    shaft_angle: float          # theta_s, rad, from position actual 0x6064 (nan before a TPDO)
    drum_angle: float           # theta_w, rad, from the configured drum encoder object
    force: float                # f, N, from the configured force object
    cia402_state: str           # e.g. "OPERATION ENABLED"
    statusword: int
    nmt_state: str              # from the node's heartbeat, e.g. "OPERATIONAL"
    fault: str                  # first latched fault of this winch, "" when healthy
    safe_pretension: bool       # True while held at safe pretension instead of the command
    target_shaft_angle: float   # rad, what the bridge sends in 0x607A
    stamp: float                # python-can timestamp of the last TPDO with statusword/position
    #: rad, the last plausible drum angle: the one the bounds of the target refer to
    reference_drum_angle: float = math.nan
    #: N, spring force the target asks for at that drum angle (J-3 eq. (5), static term)
    commanded_force: float = math.nan

    @property
    def faulted(self) -> bool:
        return bool(self.fault)


def _sdo_detail(error: Exception) -> str:
    if isinstance(error, SdoAbortedError):
        return f"SDO abort 0x{error.code:08X} ({error})"
    if isinstance(error, SdoCommunicationError):
        return f"no SDO response ({error}): is the node powered and on the bus?"
    return f"{type(error).__name__}: {error}"


class NodeLink:
    """One node of the bus as the bridge sees it (see the module docstring)."""

    def __init__(self, network: canopen.Network, config: NodeConfig, dictionary: ObjectDictionary,
                 sdo_timeout: float,
                 on_heartbeat: Callable[[NodeLink, int], None],
                 on_emcy: Callable[[NodeLink, EmcyError], None],
                 on_tpdo: Callable[[NodeLink, PdoMap, frozenset, float], None],
                 on_bad_tpdo: Callable[[NodeLink, PdoMap, Exception], None],
                 cancelled: Callable[[], str] = lambda: ""):
        self.config = config
        self.node_id = config.node_id
        self.dictionary = dictionary
        self.node = canopen.RemoteNode(config.node_id, dictionary)
        network.add_node(self.node)
        self.node.sdo.RESPONSE_TIMEOUT = sdo_timeout
        self._on_heartbeat = on_heartbeat
        self._on_emcy = on_emcy
        self._on_tpdo = on_tpdo
        self._on_bad_tpdo = on_bad_tpdo
        #: A bring-up step is not started while this returns a reason (stop() was called).
        self.cancelled = cancelled
        self.node.nmt.add_heartbeat_callback(self._heartbeat_received)
        self.node.emcy.add_callback(self._emcy_received)
        for pdo_map in self.node.tpdo.map.values():
            pdo_map.add_callback(self._tpdo_received)
        self.reset_runtime()

    # ---------------------------------------------------------------- runtime state
    def reset_runtime(self) -> None:
        self.heartbeat_time: float | None = None    # monotonic time of the last heartbeat
        self.heartbeat_state: int | None = None     # NMT state it reported
        self.heartbeat_lost = False
        self.started = False                         # NMT started by this bridge session
        self.values: dict[tuple[int, int], Any] = {}
        self.value_time: dict[tuple[int, int], float] = {}
        self.value_stamp: dict[tuple[int, int], float] = {}
        self.last_emcy: EmcyError | None = None

    @property
    def label(self) -> str:
        if self.config.drive_of:
            return f"{self.config.drive_of} drive (node {self.node_id})"
        return f"sensor node {self.node_id}"

    @property
    def nmt_state_name(self) -> str:
        if self.heartbeat_state is None:
            return "UNKNOWN"
        return NMT_STATES.get(self.heartbeat_state, f"0x{self.heartbeat_state:02X}")

    def forget_feedback(self) -> None:
        """Drop what the node sent (before reconfiguring it), so it cannot look stale."""
        self.started = False
        self.values.clear()
        self.value_time.clear()

    def value_received(self, key: tuple[int, int]) -> float | None:
        """Monotonic time the value ``key`` was last received (None: not since the start)."""
        return self.value_time.get(key)

    def _heartbeat_received(self, state: int) -> None:
        self.heartbeat_time = time.monotonic()
        self.heartbeat_state = state
        self._on_heartbeat(self, state)

    def _emcy_received(self, error: EmcyError) -> None:
        self.last_emcy = error
        self._on_emcy(self, error)

    def transmit_frame_lengths(self) -> dict[int, tuple[int, str]]:
        """COB-ID -> (data length in bytes, name) of every enabled TPDO of the node."""
        lengths = {}
        for number, pdo_map in self.node.tpdo.map.items():
            if pdo_map.enabled and pdo_map.cob_id:
                bits = sum(var.length for var in pdo_map.map)
                lengths[pdo_map.cob_id] = ((bits + 7) // 8, f"TPDO {number} of {self.label}")
        return lengths

    def receive_cob_ids(self) -> dict[int, str]:
        """COB-ID -> name of every enabled RPDO of the node (frames only the bridge sends)."""
        return {pdo_map.cob_id: f"RPDO {number} of {self.label}"
                for number, pdo_map in self.node.rpdo.map.items()
                if pdo_map.enabled and pdo_map.cob_id}

    def _tpdo_received(self, pdo_map: PdoMap) -> None:
        """A TPDO of the mapped length (the bridge screens lengths before the library)."""
        now = time.monotonic()
        try:
            decoded = {(var.index, var.subindex): var.raw for var in pdo_map.map if var.length}
        except Exception as error:   # struct / value errors: a frame that does not decode
            self._on_bad_tpdo(self, pdo_map, error)
            return
        for key, raw in decoded.items():
            self.values[key] = raw
            self.value_time[key] = now
            self.value_stamp[key] = pdo_map.timestamp or 0.0
        self._on_tpdo(self, pdo_map, frozenset(decoded), now)

    # ---------------------------------------------------------------- bring-up steps
    def _step(self, step: str, action: Callable[[], Any], cancellable: bool = True) -> Any:
        reason = self.cancelled() if cancellable else ""
        if reason:
            raise BringUpCancelled(reason, self.config.drive_of, self.node_id, step)
        try:
            return action()
        except (SdoAbortedError, SdoCommunicationError, can.CanError, canopen.nmt.NmtError,
                KeyError, ValueError) as error:
            raise BringUpError(self.config.drive_of, self.node_id, step, _sdo_detail(error)) \
                from error

    def sdo_read(self, index: int, subindex: int, what: str) -> Any:
        def read() -> Any:
            entry = self.node.sdo[index]
            return (entry[subindex] if subindex or not hasattr(entry, "raw") else entry).raw
        return self._step(f"SDO read 0x{index:04X}:{subindex:02X} {what}", read)

    def sdo_write(self, index: int, subindex: int, value: Any, what: str,
                  cancellable: bool = True) -> None:
        def write() -> None:
            entry = self.node.sdo[index]
            target = entry[subindex] if subindex or not hasattr(entry, "raw") else entry
            target.raw = value
        self._step(f"SDO write 0x{index:04X}:{subindex:02X} {what} = {value}", write, cancellable)

    def send_nmt(self, command: str, cancellable: bool = True) -> None:
        def send() -> None:
            self.node.nmt.state = command
        self._step(f"NMT {command.lower()}", send, cancellable)

    def configure(self, config: BridgeConfig, winches: tuple[WinchConfig, ...]) -> list[str]:
        """Every SDO step of the bring-up of this node, in PRE-OPERATIONAL. Returns warnings."""
        warnings: list[str] = []
        self.send_nmt("PRE-OPERATIONAL")
        device_type = self.sdo_read(0x1000, 0, "device type")
        drive = self.config.drive_of is not None
        if drive and device_type & 0xFFFF != cia402.DEVICE_PROFILE_402:
            raise BringUpError(self.config.drive_of, self.node_id, "check device type",
                               f"device type 0x{device_type:08X} is not a CiA 402 drive "
                               f"(profile {device_type & 0xFFFF}, expected 402)")
        self.sdo_write(0x1017, 0, int(round(config.heartbeat_period * 1000.0)),
                       "producer heartbeat time (ms)")
        if 0x1016 in self.dictionary and config.drive_heartbeat_timeout > 0.0:
            consumer = (config.master_node_id << 16) | int(round(config.drive_heartbeat_timeout
                                                                 * 1000.0))
            self.sdo_write(0x1016, 1, consumer, "consumer heartbeat time of the master")
        if 0x1006 in self.dictionary:
            self.sdo_write(0x1006, 0, int(round(config.sync_period * 1e6)),
                           "communication cycle period (us)")
        if drive:
            self._configure_drive(config, warnings)
        self._configure_transmit_pdos(winches)
        if drive:
            self._configure_receive_pdo()
        return warnings

    def _configure_drive(self, config: BridgeConfig, warnings: list[str]) -> None:
        self.sdo_write(cia402.MODES_OF_OPERATION, 0, cia402.CYCLIC_SYNCHRONOUS_POSITION,
                       "modes of operation (cyclic synchronous position)")
        if cia402.MODES_OF_OPERATION_DISPLAY in self.dictionary:
            shown = self.sdo_read(cia402.MODES_OF_OPERATION_DISPLAY, 0,
                                  "modes of operation display")
            if shown != cia402.CYCLIC_SYNCHRONOUS_POSITION:
                raise BringUpError(self.config.drive_of, self.node_id, "check modes of operation",
                                   f"0x6061 shows mode {shown}, not 8 (cyclic synchronous "
                                   "position): the drive does not support it?")
        if cia402.INTERPOLATION_TIME_PERIOD in self.dictionary:
            encoded = _interpolation_period(config.sync_period)
            if encoded is None:
                warnings.append(f"{self.label}: sync period {config.sync_period} s cannot be "
                                "written to 0x60C2 (value 1..255 x 10^-3..-6 s); left as is")
            else:
                self.sdo_write(cia402.INTERPOLATION_TIME_PERIOD, 1, encoded[0],
                               "interpolation time period value")
                self.sdo_write(cia402.INTERPOLATION_TIME_PERIOD, 2, encoded[1],
                               "interpolation time index")

    def _configure_transmit_pdos(self, winches: tuple[WinchConfig, ...]) -> None:
        objects = transmit_objects(self.node_id, self.config.drive_of, winches, self.dictionary)
        plan = plan_transmit_pdos(objects, len(self.node.tpdo.map), self.node_id,
                                  self.config.eds_key)
        for position, (number, pdo_map) in enumerate(sorted(self.node.tpdo.map.items())):
            step = f"TPDO {number} mapping"
            self._step(f"{step} (read)", pdo_map.read)
            pdo_map.clear()
            if position < len(plan):
                for index, subindex, bits in plan[position]:
                    if pdo_map.add_variable(index, subindex, bits) is None:
                        raise BringUpError(self.config.drive_of, self.node_id, step,
                                           f"object 0x{index:04X}:{subindex:02X} is not in "
                                           "the EDS")
                pdo_map.cob_id = pdo_map.predefined_cob_id or pdo_map.cob_id
                pdo_map.trans_type = _SYNCHRONOUS_EVERY_SYNC
                pdo_map.enabled = True
            else:
                pdo_map.enabled = False
            self._step(f"{step} (write)", pdo_map.save)

    def _configure_receive_pdo(self) -> None:
        for position, (number, pdo_map) in enumerate(sorted(self.node.rpdo.map.items())):
            step = f"RPDO {number} mapping"
            self._step(f"{step} (read)", pdo_map.read)
            pdo_map.clear()
            if position == 0:
                for index in (cia402.CONTROLWORD, cia402.TARGET_POSITION):
                    if pdo_map.add_variable(index) is None:
                        raise BringUpError(self.config.drive_of, self.node_id, step,
                                           f"object 0x{index:04X} is not in the EDS")
                pdo_map.cob_id = pdo_map.predefined_cob_id or pdo_map.cob_id
                pdo_map.trans_type = _SYNCHRONOUS_EVERY_SYNC   # applied by the drive on SYNC
                pdo_map.enabled = True
            else:
                pdo_map.enabled = False
            self._step(f"{step} (write)", pdo_map.save)


def _interpolation_period(period: float) -> tuple[int, int] | None:
    """0x60C2 encoding of a period: value (1..255) x 10^index s, index -3..-6."""
    for exponent in (-3, -4, -5, -6):
        value = period / 10.0 ** exponent
        if abs(value - round(value)) < 1e-6 and 1 <= round(value) <= 255:
            return int(round(value)), exponent
    return None


class WinchDrive:
    """The bridge's record of one winch drive: outputs it sends and feedback it received."""

    def __init__(self, config: WinchConfig, link: NodeLink, drum_link: NodeLink,
                 force_link: NodeLink):
        self.config = config
        self.name = config.name
        self.link = link
        self.drum_link = drum_link
        self.force_link = force_link
        self.reset_runtime()

    def reset_runtime(self) -> None:
        self.controlword = cia402.CW_DISABLE_VOLTAGE
        self.target_counts: int | None = None
        self.target_drum_angle = math.nan    # the drum reference it was computed at, rad
        self.window_drum_angle = math.nan    # the drum angle of the last force window, rad
        self.window_lag_since = math.nan     # the drum ahead of the window since (clock)
        self.enabled = False                 # brought to OPERATION ENABLED by the bridge
        self.supervised = False              # CiA 402 faults of this drive are watched
        self.outputs_ready = False           # RPDO 1 is mapped: the cycle may fill it
        self.fault = ""
        self.fault_kinds: set[str] = set()
        self.command_angle = math.nan
        self.command_time: float | None = None   # monotonic time of the last accepted command
        self.holding_safe = True
        # Plausibility of the feedback: the last shaft position (counts) and drum angle (rad)
        # that moved no further than max_speed allows, with their monotonic receipt times, the
        # SYNC interval their motion credit counts from and the earliest SYNC they can have
        # answered (policy.SafePretensionPolicy.check_feedback).
        self.shaft_reference: int | None = None
        self.shaft_reference_time = -math.inf
        self.shaft_reference_sync = -1
        self.shaft_reference_origin = -1
        self.shaft_reference_floor = -1
        self.drum_reference = math.nan
        self.drum_reference_time = -math.inf
        self.drum_reference_sync = -1
        self.drum_reference_origin = -1
        self.drum_reference_floor = -1
        self.implausible: dict[str, str] = {}    # signal -> why its last sample was refused

    # ---------------------------------------------------------------- feedback
    @property
    def statusword(self) -> int | None:
        return self.link.values.get((cia402.STATUSWORD, 0))

    @property
    def cia402_state(self) -> cia402.Cia402State:
        word = self.statusword
        return cia402.Cia402State.UNKNOWN if word is None else cia402.state_from_statusword(word)

    @property
    def position_counts(self) -> int | None:
        return self.link.values.get((cia402.POSITION_ACTUAL, 0))

    @property
    def shaft_angle(self) -> float:
        counts = self.position_counts
        return math.nan if counts is None else self.config.shaft_angle_from_counts(counts)

    def _signal(self, link: NodeLink, source) -> float:
        raw = link.values.get((source.index, source.subindex))
        return math.nan if raw is None else source.to_si(raw)

    @property
    def drum_angle(self) -> float:
        return self._signal(self.drum_link, self.config.drum_angle)

    @property
    def force(self) -> float:
        return self._signal(self.force_link, self.config.force)

    def feedback_received(self) -> float | None:
        """Monotonic time of the last statusword / position TPDO (None: none yet)."""
        return self.link.value_received((cia402.STATUSWORD, 0))

    def drum_received(self) -> float | None:
        source = self.config.drum_angle
        return self.drum_link.value_received((source.index, source.subindex))

    def force_received(self) -> float | None:
        source = self.config.force
        return self.force_link.value_received((source.index, source.subindex))

    @property
    def feedback_stamp(self) -> float:
        return self.link.value_stamp.get((cia402.STATUSWORD, 0), math.nan)

    # ---------------------------------------------------------------- outputs
    @property
    def receive_pdo(self) -> PdoMap:
        return self.link.node.rpdo[1]

    def output_frame(self) -> tuple[int, bytes] | None:
        """(COB-ID, data) of RPDO 1 with controlword and target position, encoded now (the
        cycle sends it); None while RPDO 1 is not mapped or no target is set."""
        pdo_map = self.receive_pdo
        if not self.outputs_ready or self.target_counts is None or not pdo_map.cob_id:
            return None
        pdo_map[cia402.CONTROLWORD].raw = self.controlword
        pdo_map[cia402.TARGET_POSITION].raw = self.target_counts
        data = bytes(pdo_map.data)
        expected = (sum(var.length for var in pdo_map.map) + 7) // 8
        if len(data) != expected:   # never send what the drive would decode differently
            raise RuntimeError(f"RPDO 1 of {self.link.label} encodes to {len(data)} bytes, "
                               f"its mapping has {expected}")
        return pdo_map.cob_id, data

    def state(self, phase_running: bool) -> WinchDriveState:
        target = (math.nan if self.target_counts is None
                  else self.config.shaft_angle_from_counts(self.target_counts))
        commanded = (self.config.spring_force(target, self.drum_reference)
                     if math.isfinite(target) else math.nan)
        word = self.statusword
        return WinchDriveState(
            name=self.name, shaft_angle=self.shaft_angle, drum_angle=self.drum_angle,
            force=self.force, cia402_state=self.cia402_state.label,
            statusword=-1 if word is None else word, nmt_state=self.link.nmt_state_name,
            fault=self.fault, safe_pretension=self.holding_safe or not phase_running,
            target_shaft_angle=target, stamp=self.feedback_stamp,
            reference_drum_angle=self.drum_reference, commanded_force=commanded)
