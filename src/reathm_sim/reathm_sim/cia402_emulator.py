"""An emulated CiA 402 winch drive on a CANopen bus, for testing the CAN edge without hardware.

Each :class:`Cia402DriveEmulator` is a ``canopen.LocalNode`` built from an EDS (by default
the winch drive's of the driver package, ``package://reathm_winch_driver/eds/winch_drive.eds``,
the one the CAN configurations name) with the device side of a servo drive in cyclic
synchronous position mode:

* NMT slave with boot-up message and heartbeat producer (0x1017) from the canopen library, and
  a heartbeat consumer (0x1016) that faults the drive (EMCY 0x8130) when the master goes silent
  for longer than the consumer time while the emulator watched (a real drive's firmware does
  not stall; time in which the emulator's own process was held up is not the master's
  silence, :class:`~reathm_common.watched_time.WatchedTime`);
* SDO server (library) with the PDO configuration written by the master applied on NMT start,
  and mapping entries checked against the EDS (abort 0x06040041 / 0x06040042);
* its own controlword (0x6040) -> statusword (0x6041) state machine after CiA 402: SWITCH ON
  DISABLED, READY TO SWITCH ON, SWITCHED ON, OPERATION ENABLED, QUICK STOP ACTIVE, FAULT
  REACTION ACTIVE, FAULT, with the numbered transitions of the profile; modes of operation
  0x6060 / display 0x6061 (only 8 = cyclic synchronous position is accepted);
* synchronous RPDOs latched and applied on SYNC, synchronous TPDOs sent on SYNC;
* a shaft that follows the target position 0x607A with a pure delay of ``servo_delay``, stepped
  on SYNC: J-3 eq. (1) with h(s) = 1, theta_s(t) = theta_c(t - tau_cs), as measured on the
  J-3 servomotor (its Fig. 4);
* manufacturer objects for the drum encoder (0x2100) and the cable force input (0x2110). The
  drum stands still unless the test moves it (J-3 configuration 1: the end effector is fixed);
  the force is the static clockspring term of J-3 eq. (5), f = k_theta_r (theta_s - theta_w -
  theta_0), with theta_s the emulated shaft.

Fault injection for tests: :meth:`inject_fault` (EMCY + FAULT), :meth:`stop_heartbeat`,
:attr:`safe_torque_off` (the drive cannot reach OPERATION ENABLED). :class:`InterruptibleBus`
wraps a python-can bus whose transmissions (and receptions) can be made to fail like a
controller in bus-off. Everything runs in-process on python-can's ``virtual`` interface, where
several Bus objects on one channel name see each other's frames.
"""
from __future__ import annotations

import contextlib
import enum
import math
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import canopen
from canopen.objectdictionary import ODArray, ODRecord
from canopen.sdo import SdoAbortedError
from reathm_common.waiting import wait_until
from reathm_common.paths import resolve_package_url
from reathm_common.watched_time import WatchedTime

__all__ = [
    "WINCH_DRIVE_EDS",
    "DriveMechanics",
    "DeviceState",
    "SyncRecord",
    "Cia402DriveEmulator",
    "EmulatedDriveRack",
    "InterruptibleBus",
]

#: The EDS of the emulated drive: the winch drive's, shipped (and installed to share/) with the
#: driver package, resolved as the bridge resolves it.
WINCH_DRIVE_EDS = resolve_package_url("package://reathm_winch_driver/eds/winch_drive.eds",
                                      "WINCH_DRIVE_EDS").resolve()

# SDO abort codes (CiA 301).
_ABORT_CANNOT_MAP = 0x06040041
_ABORT_PDO_LENGTH = 0x06040042
_ABORT_VALUE_RANGE = 0x06090030
_ABORT_NOT_IN_OD = 0x06020000

# EMCY codes (CiA 301 / CiA 402).
EMCY_HEARTBEAT_ERROR = 0x8130
_SUPERVISOR_IDLE = 0.5      # s, the supervisor's longest sleep when no deadline stands
_SUPERVISOR_LATE = 0.001    # s, how far past a heartbeat deadline the supervisor wakes
#: While the consumer is armed the supervisor wakes at least this many times per consumer
#: time, so that a hold-up of its own process is seen for what it is (WatchedTime).
_SUPERVISOR_WATCHES = 4
EMCY_SAFE_TORQUE_OFF = 0x5400

_OPERATIONAL = "OPERATIONAL"
_CYCLIC_SYNCHRONOUS_POSITION = 8


class DeviceState(enum.Enum):
    """Device side of the CiA 402 state machine; values are the statusword bits 0-3, 5, 6."""

    NOT_READY_TO_SWITCH_ON = 0x0000
    SWITCH_ON_DISABLED = 0x0040
    READY_TO_SWITCH_ON = 0x0021
    SWITCHED_ON = 0x0023
    OPERATION_ENABLED = 0x0027
    QUICK_STOP_ACTIVE = 0x0007
    FAULT_REACTION_ACTIVE = 0x000F
    FAULT = 0x0008

    @property
    def label(self) -> str:
        return self.name.replace("_", " ")


_VOLTAGE_ENABLED_STATES = (DeviceState.READY_TO_SWITCH_ON, DeviceState.SWITCHED_ON,
                           DeviceState.OPERATION_ENABLED, DeviceState.QUICK_STOP_ACTIVE,
                           DeviceState.FAULT_REACTION_ACTIVE)
_STATUS_VOLTAGE_ENABLED = 1 << 4
_STATUS_REMOTE = 1 << 9
_STATUS_TARGET_REACHED = 1 << 10
_STATUS_FOLLOWING_COMMAND = 1 << 12   # CSP: drive follows the target value


@dataclass(frozen=True)
class DriveMechanics:
    """What sits behind the emulated drive: motor, drum encoder, clockspring, load cell."""

    position_scale: float = 2.0 * math.pi / 2 ** 20   # rad per count of 0x607A / 0x6064
    drum_scale: float = 2.0 * math.pi / 2 ** 14       # rad per count of the drum encoder
    force_scale: float = 0.001                        # N per count of the force input
    servo_delay: float = 0.015                        # s, tau_cs of J-3 eq. (1)
    spring_stiffness: float = 8.0                     # N/rad, k_theta_r of J-3 eq. (5)
    spring_offset: float = 0.0                        # rad, theta_0 of J-3 eq. (5)
    default_cycle_period: float = 0.005               # s, used while 0x1006 is 0

    def __post_init__(self) -> None:
        for name in ("position_scale", "drum_scale", "force_scale", "spring_stiffness",
                     "default_cycle_period"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"DriveMechanics.{name} must be finite and > 0, got {value}")
        if not math.isfinite(self.servo_delay) or self.servo_delay < 0.0:
            raise ValueError(f"DriveMechanics.servo_delay must be finite and >= 0, "
                             f"got {self.servo_delay}")
        if not math.isfinite(self.spring_offset):
            raise ValueError(f"DriveMechanics.spring_offset must be finite, "
                             f"got {self.spring_offset}")


@dataclass(frozen=True)
class SyncRecord:
    """What the emulated drive did on one SYNC (recorded when history is enabled)."""

    sync_index: int          # SYNCs processed in OPERATIONAL since construction
    target_position: int     # counts of 0x607A in force at this SYNC
    position_actual: int     # counts of 0x6064 after the servo step
    state: DeviceState
    timestamp: float         # python-can timestamp of the SYNC frame


def _error_register_for(code: int) -> int:
    """CiA 301 error register (0x1001) bits for an EMCY code: bit 0 generic, 1 current,
    2 voltage, 3 temperature, 4 communication."""
    group = code & 0xF000
    extra = {0x2000: 0x02, 0x3000: 0x04, 0x4000: 0x08, 0x8000: 0x10}.get(group, 0x00)
    return 0x01 | extra


class Cia402DriveEmulator:
    """One emulated CiA 402 winch drive on a ``canopen.Network`` (see the module docstring).

    ``network`` must be connected. Several emulators may share one network (one notifier
    thread for all of them). ``record_history`` > 0 keeps that many :class:`SyncRecord`.
    """

    def __init__(self, network: canopen.Network, node_id: int, *,
                 eds: str | Path = WINCH_DRIVE_EDS,
                 mechanics: DriveMechanics | None = None,
                 shaft_angle: float = 0.0,
                 drum_angle: float = 0.0,
                 drum_object: tuple[int, int] = (0x2100, 0),
                 force_object: tuple[int, int] = (0x2110, 0),
                 record_history: int = 0):
        if not 1 <= node_id <= 127:
            raise ValueError(f"node_id must be in 1..127, got {node_id}")
        for name, value in (("shaft_angle", shaft_angle), ("drum_angle", drum_angle)):
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        self.mechanics = mechanics or DriveMechanics()
        self.network = network
        self.node_id = node_id
        self.node = canopen.LocalNode(node_id, str(eds))
        for index, subindex in (drum_object, force_object):
            self._find_object(index, subindex)
        self._drum_object = drum_object
        self._force_object = force_object
        self._lock = threading.RLock()
        self._changed = threading.Condition(self._lock)

        # Drive firmware state.
        self._state = DeviceState.NOT_READY_TO_SWITCH_ON
        self._controlword = 0
        self._previous_controlword = 0
        self._mode = 0
        self._target = self._counts(shaft_angle)
        self._position = self._target
        self._drum_angle = drum_angle
        self._error_code = 0
        self._error_register = 0
        self._fault_persistent = False
        self._fault_reaction_end = 0.0
        self._safe_torque_off = False
        self._delay_line: deque[int] = deque([self._position])
        self._cycle_period = 0.0
        self._sync_count = 0
        self._pending_rpdo: list[list[tuple[int, int, Any]]] = []
        self._tpdo_last: dict[int, bytes] = {}
        self.history: deque[SyncRecord] = deque(maxlen=record_history or 1)
        self._record = record_history > 0
        self.emcy_sent: list[int] = []

        # Heartbeat consumer (0x1016:01) of the master.
        self._consumer_node = 0
        self._consumer_timeout = 0.0
        self._consumer_last: float | None = None
        self._consumer_watch = WatchedTime(threshold=0.0, horizon=1.0)   # set with 0x1016
        self._heartbeat_stopped = False

        network.add_node(self.node)
        self.node.add_read_callback(self._on_read)
        self.node.add_write_callback(self._on_write)
        network.subscribe(0x80, self._on_sync)
        network.subscribe(0, self._on_nmt)
        for pdo_map in self.node.rpdo.map.values():
            pdo_map.add_callback(self._on_rpdo)
        self._update_delay_line_length()

        self._closed = threading.Event()
        self._supervisor_wake = threading.Event()   # a new deadline (see _supervise)
        self._supervisor = threading.Thread(target=self._supervise, daemon=True,
                                            name=f"cia402-emulator-{node_id}")
        self._supervisor.start()
        self._boot()

    # ----------------------------------------------------------------- public, for tests
    @property
    def state(self) -> DeviceState:
        with self._lock:
            return self._state

    @property
    def statusword(self) -> int:
        with self._lock:
            return self._statusword()

    @property
    def nmt_state(self) -> str:
        return self.node.nmt.state

    @property
    def shaft_angle(self) -> float:
        """theta_s, rad."""
        with self._lock:
            return self._position * self.mechanics.position_scale

    @property
    def target_angle(self) -> float:
        with self._lock:
            return self._target * self.mechanics.position_scale

    @property
    def drum_angle(self) -> float:
        with self._lock:
            return self._drum_angle

    def set_drum_angle(self, drum_angle: float) -> None:
        """Move the drum (theta_w, rad), e.g. as the platform pulls the cable."""
        if not math.isfinite(drum_angle):
            raise ValueError(f"drum_angle must be finite, got {drum_angle}")
        with self._lock:
            self._drum_angle = drum_angle

    @property
    def force(self) -> float:
        """Cable force, N: static clockspring term of J-3 eq. (5)."""
        with self._lock:
            return self._force()

    @property
    def sync_count(self) -> int:
        with self._lock:
            return self._sync_count

    @property
    def delay_cycles(self) -> int:
        """The servo delay in SYNC cycles, from 0x1006 (or the default cycle period)."""
        with self._lock:
            return len(self._delay_line) - 1

    @property
    def error_code(self) -> int:
        with self._lock:
            return self._error_code

    @property
    def safe_torque_off(self) -> bool:
        """STO input: while active the power stage cannot be enabled, so transitions 4 and 16
        to OPERATION ENABLED are refused; activating it in OPERATION ENABLED faults the drive."""
        with self._lock:
            return self._safe_torque_off

    @safe_torque_off.setter
    def safe_torque_off(self, active: bool) -> None:
        with self._lock:
            self._safe_torque_off = bool(active)
            if active and self._state in (DeviceState.OPERATION_ENABLED,
                                          DeviceState.QUICK_STOP_ACTIVE):
                self._enter_fault(EMCY_SAFE_TORQUE_OFF, persistent=False)

    def inject_fault(self, code: int = 0x2310, *, persistent: bool = False) -> None:
        """A drive fault: FAULT REACTION ACTIVE, EMCY ``code`` with the matching error register,
        0x603F = code, then FAULT. A persistent fault survives fault resets until
        :meth:`clear_fault`."""
        if not 0x1000 <= code <= 0xFFFF:
            raise ValueError(f"EMCY code must be in 0x1000..0xFFFF, got 0x{code:X}")
        with self._lock:
            self._enter_fault(code, persistent=persistent)

    def clear_fault(self) -> None:
        """Remove the cause of a persistent fault (a fault reset is still needed)."""
        with self._lock:
            self._fault_persistent = False

    def stop_heartbeat(self) -> None:
        """Stop the heartbeat producer (the drive keeps working otherwise)."""
        with self._lock:
            self._heartbeat_stopped = True
            self.node.nmt.stop_heartbeat()

    def resume_heartbeat(self) -> None:
        with self._lock:
            self._heartbeat_stopped = False
            period_ms = self.node.sdo[0x1017].raw
            if period_ms:
                self.node.nmt.start_heartbeat(period_ms)

    def wait_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Wait (on SYNCs and state changes) until ``predicate()`` holds; False on timeout."""
        return wait_until(self._changed, predicate, timeout)

    def close(self) -> None:
        """Stop the supervisor thread and the heartbeat; leave the network to its owner."""
        self._closed.set()
        self._supervisor_wake.set()
        self._supervisor.join(timeout=1.0)
        with contextlib.suppress(Exception):  # the bus may already be gone
            self.node.nmt.stop_heartbeat()

    # ----------------------------------------------------------------- firmware
    def _counts(self, angle: float) -> int:
        return int(round(angle / self.mechanics.position_scale))

    def _force(self) -> float:
        shaft = self._position * self.mechanics.position_scale
        return self.mechanics.spring_stiffness * (shaft - self._drum_angle
                                                  - self.mechanics.spring_offset)

    def _statusword(self) -> int:
        word = self._state.value | _STATUS_REMOTE
        if self._state in _VOLTAGE_ENABLED_STATES:
            word |= _STATUS_VOLTAGE_ENABLED
        if (self._state is DeviceState.OPERATION_ENABLED
                and self._mode == _CYCLIC_SYNCHRONOUS_POSITION):
            word |= _STATUS_FOLLOWING_COMMAND
            if self._position == self._target:
                word |= _STATUS_TARGET_REACHED
        return word

    def _find_object(self, index: int, subindex: int):
        dictionary = self.node.object_dictionary
        if index not in dictionary:
            raise KeyError(f"object 0x{index:04X} not in the EDS of node {self.node_id}")
        entry = dictionary[index]
        if isinstance(entry, (ODRecord, ODArray)):
            if subindex not in entry:
                raise KeyError(f"object 0x{index:04X}:{subindex:02X} not in the EDS of node "
                               f"{self.node_id}")
            return entry[subindex]
        if subindex:
            raise KeyError(
                f"object 0x{index:04X} of node {self.node_id} has no subindex {subindex}")
        return entry

    def _boot(self) -> None:
        """Power-on / NMT reset: boot-up message, then PRE-OPERATIONAL (heartbeat from 0x1017),
        and the CiA 402 self-test: NOT READY TO SWITCH ON -> SWITCH ON DISABLED (transition 1)."""
        with self._lock:
            self.node.nmt.stop_heartbeat()
            self._consumer_node, self._consumer_timeout, self._consumer_last = 0, 0.0, None
            self._state = DeviceState.NOT_READY_TO_SWITCH_ON
            self.node.nmt.send_command(0x81)   # -> INITIALISING, sends the boot-up message
            self.node.nmt.send_command(0x80)   # -> PRE-OPERATIONAL, starts 0x1017 heartbeat
            if self._heartbeat_stopped:
                self.node.nmt.stop_heartbeat()
            self._state = (DeviceState.FAULT if self._fault_persistent
                           else DeviceState.SWITCH_ON_DISABLED)
            self._changed.notify_all()

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        command, node_id = struct.unpack_from("BB", data)
        if node_id not in (0, self.node_id):
            return
        with self._lock:
            if command in (0x81, 0x82):      # reset node / reset communication
                if command == 0x81:          # reset node = power cycle of the application
                    self.node.data_store.clear()
                    self._mode = 0
                    self._controlword = self._previous_controlword = 0
                    self._target = self._position
                    if not self._fault_persistent:
                        self._error_code = self._error_register = 0
                else:
                    for index in [i for i in self.node.data_store if 0x1000 <= i <= 0x1FFF]:
                        del self.node.data_store[index]
                self._boot()
                return
            if command == 0x01:              # start remote node: apply the PDO configuration
                self.node.tpdo.read(from_od=False)
                self.node.rpdo.read(from_od=False)
                self._pending_rpdo.clear()
                self._tpdo_last.clear()
            self._changed.notify_all()

    def _on_read(self, index: int, subindex: int, od) -> Any:
        with self._lock:
            if index == 0x6041:
                return self._statusword()
            if index == 0x6064:
                return self._position
            if index == 0x607A:
                return self._target
            if index == 0x6040:
                return self._controlword
            if index == 0x6060:
                return self._mode
            if index == 0x6061:
                return self._mode
            if index == 0x603F:
                return self._error_code
            if index == 0x1001:
                return self._error_register
            if (index, subindex) == self._drum_object:
                return int(round(self._drum_angle / self.mechanics.drum_scale))
            if (index, subindex) == self._force_object:
                return int(round(self._force() / self.mechanics.force_scale))
        return None

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        """SDO writes (and the library's own writes) of the object dictionary."""
        with self._lock:
            if 0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF:
                self._check_mapping(index, subindex, od.decode_raw(data))
                return
            value = od.decode_raw(data)
            if index == 0x1006:
                self._cycle_period = value * 1e-6
                self._update_delay_line_length()
            elif index == 0x1016 and subindex == 1:
                self._consumer_node = (value >> 16) & 0x7F
                self._consumer_timeout = (value & 0xFFFF) / 1000.0
                self._consumer_last = None
                watch = self._consumer_timeout / _SUPERVISOR_WATCHES
                self._consumer_watch = WatchedTime(threshold=watch / 2.0,
                                                   horizon=max(2.0 * self._consumer_timeout,
                                                               2.0 * _SUPERVISOR_IDLE))
                if self._consumer_node:
                    self.network.subscribe(0x700 + self._consumer_node, self._on_master_heartbeat)
            elif index != 0x1017:  # 0x1017: the library's NMT slave (re)starts the heartbeat
                self._apply_object(index, subindex, value, via_sdo=True)
            self._changed.notify_all()
        if index == 0x1017 and self._heartbeat_stopped:
            self.node.nmt.stop_heartbeat()

    def _check_mapping(self, index: int, subindex: int, value: int) -> None:
        receive = index < 0x1A00
        if subindex == 0:
            if value > 8:
                raise SdoAbortedError(_ABORT_PDO_LENGTH)
            total = 0
            for entry in range(1, value + 1):
                raw = self.node.get_data(index, entry)
                total += int.from_bytes(raw, "little") & 0xFF
            if total > 64:
                raise SdoAbortedError(_ABORT_PDO_LENGTH)
            return
        if value == 0:
            return
        mapped_index, mapped_sub, bits = value >> 16, (value >> 8) & 0xFF, value & 0xFF
        try:
            variable = self._find_object(mapped_index, mapped_sub)
        except KeyError:
            raise SdoAbortedError(_ABORT_CANNOT_MAP) from None
        allowed = variable.writable if receive else variable.readable
        if not variable.pdo_mappable or not allowed or len(variable) != bits:
            raise SdoAbortedError(_ABORT_CANNOT_MAP)

    def _apply_object(self, index: int, subindex: int, value: Any, *, via_sdo: bool) -> None:
        if index == 0x6040:
            self._controlword = int(value)
            if via_sdo:   # an SDO write acts at once; PDO data acts on SYNC
                self._run_state_machine()
        elif index == 0x607A:
            self._target = int(value)
        elif index == 0x6060:
            if value not in (0, _CYCLIC_SYNCHRONOUS_POSITION):
                raise SdoAbortedError(_ABORT_VALUE_RANGE)
            self._mode = int(value)

    def _update_delay_line_length(self) -> None:
        period = self._cycle_period or self.mechanics.default_cycle_period
        cycles = max(0, int(round(self.mechanics.servo_delay / period)))
        self._delay_line = deque([self._position] * (cycles + 1), maxlen=cycles + 1)

    def _enter_fault(self, code: int, *, persistent: bool) -> None:
        if self._state in (DeviceState.FAULT, DeviceState.FAULT_REACTION_ACTIVE):
            self._fault_persistent = self._fault_persistent or persistent
            return
        self._state = DeviceState.FAULT_REACTION_ACTIVE
        self._error_code = code
        self._error_register = _error_register_for(code)
        self._fault_persistent = persistent
        self._fault_reaction_end = time.monotonic() + 0.01
        self._supervisor_wake.set()
        self._hold_position()
        self.emcy_sent.append(code)
        # The bus may be down: the fault stands, the EMCY is lost as on a real bus.
        with contextlib.suppress(can.CanError):
            self.node.emcy.send(code, self._error_register)
        self._changed.notify_all()

    def _hold_position(self) -> None:
        """Brake / hold: the shaft stays where it is and the delay line forgets old targets."""
        self._delay_line = deque([self._position] * self._delay_line.maxlen,
                                 maxlen=self._delay_line.maxlen)

    def _run_state_machine(self) -> None:
        """One evaluation of the controlword (CiA 402 device control, transitions 2-16)."""
        word = self._controlword
        rising_reset = bool(word & 0x80) and not (self._previous_controlword & 0x80)
        self._previous_controlword = word
        state = self._state
        enable_voltage = bool(word & 0x02)
        quick_stop = not (word & 0x04)            # bit 2 is low active
        command = word & 0x0F
        S = DeviceState
        if state is S.FAULT:
            if rising_reset and not self._fault_persistent:
                self._state = S.SWITCH_ON_DISABLED                          # 15
                self._error_code = 0
                self._error_register = 0
                with contextlib.suppress(can.CanError):  # a lost EMCY reset, as on a real bus
                    self.node.emcy.reset()
            return
        if state in (S.FAULT_REACTION_ACTIVE, S.NOT_READY_TO_SWITCH_ON):
            return
        if not enable_voltage:                                              # disable voltage
            if state is not S.SWITCH_ON_DISABLED:
                self._state = S.SWITCH_ON_DISABLED                          # 7, 9, 10, 12
                self._hold_position()
            return
        if quick_stop:
            if state is S.OPERATION_ENABLED:
                self._state = S.QUICK_STOP_ACTIVE                           # 11
                self._hold_position()
            elif state in (S.READY_TO_SWITCH_ON, S.SWITCHED_ON):
                self._state = S.SWITCH_ON_DISABLED                          # 7, 10
            return
        if command & 0x07 == 0x06:                                          # shutdown
            if state in (S.SWITCH_ON_DISABLED, S.SWITCHED_ON, S.OPERATION_ENABLED):
                if state is S.OPERATION_ENABLED:
                    self._hold_position()
                self._state = S.READY_TO_SWITCH_ON                          # 2, 6, 8
            return
        if command == 0x07:                                                 # switch on
            if state is S.READY_TO_SWITCH_ON:
                self._state = S.SWITCHED_ON                                 # 3
            elif state is S.OPERATION_ENABLED:
                self._state = S.SWITCHED_ON                                 # 5
                self._hold_position()
            return
        if command == 0x0F:                                                 # enable operation
            if state is S.READY_TO_SWITCH_ON:
                self._state = S.SWITCHED_ON                                 # 3, then 4 next
            elif state in (S.SWITCHED_ON, S.QUICK_STOP_ACTIVE) and not self._safe_torque_off:
                self._hold_position()                                       # no jump on enable
                self._state = S.OPERATION_ENABLED                           # 4, 16

    def _on_rpdo(self, pdo_map) -> None:
        values = [(var.index, var.subindex, var.raw) for var in pdo_map.map if var.length]
        with self._lock:
            if pdo_map.trans_type is not None and pdo_map.trans_type <= 240:
                self._pending_rpdo.append(values)            # synchronous: act on next SYNC
            elif self.node.nmt.state == _OPERATIONAL:
                for index, subindex, value in values:
                    self._apply_pdo_value(index, subindex, value)
                self._run_state_machine()

    def _apply_pdo_value(self, index: int, subindex: int, value: Any) -> None:
        with contextlib.suppress(SdoAbortedError):  # an invalid value by PDO is ignored
            self._apply_object(index, subindex, value, via_sdo=False)

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            if self.node.nmt.state != _OPERATIONAL:
                self._pending_rpdo.clear()
                return
            self._sync_count += 1
            for values in self._pending_rpdo:
                for index, subindex, value in values:
                    self._apply_pdo_value(index, subindex, value)
            self._pending_rpdo.clear()
            self._run_state_machine()
            self._servo_step()
            if self._record:
                self.history.append(SyncRecord(self._sync_count, self._target, self._position,
                                               self._state, timestamp))
            messages = self._transmit_pdos()
            self._changed.notify_all()
        for pdo_map in messages:
            with contextlib.suppress(can.CanError):  # the bus is down: the TPDO is lost
                pdo_map.transmit()

    def _servo_step(self) -> None:
        """J-3 eq. (1) with h(s) = 1: theta_s(k) = theta_c(k - d), d = servo_delay / cycle."""
        following = (self._state is DeviceState.OPERATION_ENABLED
                     and self._mode == _CYCLIC_SYNCHRONOUS_POSITION)
        if following:
            self._delay_line.append(self._target)
            self._position = self._delay_line[0]
        else:
            self._hold_position()

    def _transmit_pdos(self) -> list:
        due = []
        for number, pdo_map in self.node.tpdo.map.items():
            if not pdo_map.enabled or not pdo_map.map:
                continue
            trans_type = pdo_map.trans_type or 0
            for var in pdo_map.map:
                if var.length:
                    var.set_data(self.node.get_data(var.index, var.subindex))
            payload = bytes(pdo_map.data)
            if 1 <= trans_type <= 240:
                send = self._sync_count % trans_type == 0
            else:   # 0 (acyclic synchronous) and 254/255 (on change, checked on SYNC)
                send = self._tpdo_last.get(number) != payload
            if send:
                self._tpdo_last[number] = payload
                due.append(pdo_map)
        return due

    def _on_master_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self._lock:
            if self._consumer_node and can_id == 0x700 + self._consumer_node:
                if self._consumer_last is None:     # the consumer's first deadline
                    self._supervisor_wake.set()
                self._consumer_last = time.monotonic()

    def _supervise(self) -> None:
        """Heartbeat consumer (0x1016) and the end of the fault reaction, each at its deadline:
        the thread sleeps until the earlier of the two (the master's last heartbeat plus the
        consumer time, the fault reaction's end), woken early when a new one starts (a fault,
        the first heartbeat). A heartbeat that arrives meanwhile only moves the deadline on,
        seen when the thread wakes. (Polled every 5 ms instead, four drives' supervisors took
        800 wake-ups a second from the rig emulator's process, which holds the physics too.)

        The master's silence is the time since its last heartbeat less the supervisor's own
        hold-ups (waking more than half a watch late), less one consumer time at most: a
        stall of the emulator's process or host (0.4 s, seen in the rig rehearsal) stops both
        the master's heartbeats and their reading, and is no loss of the master. So while
        armed it also wakes every quarter of the consumer time, to tell such a stall from a
        silence it watched."""
        due = time.monotonic()
        while not self._closed.is_set():
            woke = time.monotonic()        # woken early (an event), it was due then
            with self._lock:
                now = time.monotonic()     # once the lock is held: waiting for it is a hold-up
                watch = self._consumer_watch
                watch.ran(now, min(due, woke))
                if (self._state is DeviceState.FAULT_REACTION_ACTIVE
                        and now >= self._fault_reaction_end):
                    self._state = DeviceState.FAULT                          # 14
                    self._changed.notify_all()
                consumer_armed = (self._consumer_node and self._consumer_timeout > 0.0
                                  and self._consumer_last is not None)
                silence = (watch.silence(self._consumer_last, now, self._consumer_timeout)
                           if consumer_armed else 0.0)
                if consumer_armed and silence > self._consumer_timeout:
                    self._consumer_last = None      # one event per loss, re-armed on reception
                    consumer_armed = False
                    self._enter_fault(EMCY_HEARTBEAT_ERROR, persistent=False)
                deadline = now + _SUPERVISOR_IDLE
                if self._state is DeviceState.FAULT_REACTION_ACTIVE:
                    deadline = min(deadline, self._fault_reaction_end)
                if consumer_armed:
                    # Just past the deadline: the loss is "more than" the consumer time.
                    deadline = min(deadline,
                                   now + self._consumer_timeout - silence + _SUPERVISOR_LATE,
                                   now + self._consumer_timeout / _SUPERVISOR_WATCHES)
                self._supervisor_wake.clear()
            due = deadline
            self._supervisor_wake.wait(max(deadline - time.monotonic(), 0.0))


class EmulatedDriveRack:
    """Several emulated drives on one python-can bus (one canopen Network; one notifier, or
    none on a bus that hands its frames over itself, ``attach_receiver``).

    The rack owns ``bus``: :meth:`close` shuts it down.
    """

    def __init__(self, bus: can.BusABC, node_ids: Iterable[int], *,
                 mechanics: DriveMechanics | Mapping[int, DriveMechanics] | None = None,
                 shaft_angles: Mapping[int, float] | None = None,
                 drum_angles: Mapping[int, float] | None = None,
                 record_history: int = 0, eds: str | Path = WINCH_DRIVE_EDS):
        self.bus = bus
        self.network = canopen.Network(bus)
        attach_receiver = getattr(bus, "attach_receiver", None)
        if attach_receiver is not None:
            # A bus that hands its frames over itself (reathm_sim.can_tcp_server.CanServerBus),
            # in its reader thread, with no Notifier: each data frame to the network, as
            # canopen's own listener does, but an exception of a drive goes to the bus (its
            # receiver_failure), which the listener would only log.
            network = self.network

            def hand_over(message: can.Message) -> None:
                if not (message.is_error_frame or message.is_remote_frame):
                    network.notify(message.arbitration_id, message.data, message.timestamp)
            attach_receiver(hand_over)
        else:
            self.network.NOTIFIER_CYCLE = 0.05   # bounds how long close() waits for it
            self.network.connect()
        self.drives: dict[int, Cia402DriveEmulator] = {}
        try:
            for node_id in node_ids:
                drive_mechanics = (mechanics.get(node_id) if isinstance(mechanics, Mapping)
                                   else mechanics)
                self.drives[node_id] = Cia402DriveEmulator(
                    self.network, node_id, eds=eds, mechanics=drive_mechanics,
                    shaft_angle=(shaft_angles or {}).get(node_id, 0.0),
                    drum_angle=(drum_angles or {}).get(node_id, 0.0),
                    record_history=record_history)
        except Exception:
            self.close()
            raise

    @classmethod
    def on_virtual_channel(cls, channel: str, node_ids: Iterable[int],
                           **kwargs) -> EmulatedDriveRack:
        """A rack on its own python-can ``virtual`` bus joined to ``channel``."""
        return cls(can.Bus(interface="virtual", channel=channel), node_ids, **kwargs)

    def __getitem__(self, node_id: int) -> Cia402DriveEmulator:
        return self.drives[node_id]

    def close(self) -> None:
        for drive in self.drives.values():
            drive.close()
        self.network.disconnect()

    def __enter__(self) -> EmulatedDriveRack:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


class InterruptibleBus(can.BusABC):
    """A python-can bus that forwards to ``inner`` and can be made to fail like a CAN
    controller in bus-off or an unplugged cable: while :attr:`send_interrupted`, ``send``
    raises ``can.CanOperationError``; while :attr:`receive_interrupted`, incoming frames are
    lost and ``recv`` raises ``can.CanOperationError``."""

    def __init__(self, inner: can.BusABC, **kwargs):
        super().__init__(channel=getattr(inner, "channel_info", "inner"), **kwargs)
        self.inner = inner
        self.channel_info = f"interruptible {getattr(inner, 'channel_info', inner)}"
        self.send_interrupted = False
        self.receive_interrupted = False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.send_interrupted:
            raise can.CanOperationError("transmit failed: controller in bus-off (emulated)")
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None):
        if self.receive_interrupted:
            while self.inner.recv(0.0) is not None:
                continue  # drop what is queued: the interface is down
            raise can.CanOperationError("receive failed: interface down (emulated)")
        return self.inner.recv(timeout), False

    def shutdown(self) -> None:
        super().shutdown()
        self.inner.shutdown()
