"""Configuration of the CANopen bridge of one bus, read from the node's flat parameter dict.

Keys (all below ``can.``; defaults in brackets)::

    can.interface [socketcan]  can.channel [can0]  can.bitrate [1000000]   (used by open_bus)
                                       interface slcan: channel a serial device (/dev/ttyACM0,
                                       COM3) or pyserial's URL socket://HOST:PORT (an slcan
                                       adapter behind TCP, e.g. reathm_sim's rig emulator);
                                       bitrate one of slcan's (SLCAN_BITRATES)
                                       interface socketcand: channel the bus name the
                                       socketcand daemon serves (can0), at can.socketcand.host
                                       and can.socketcand.port [29536] (TCP)
    can.connect_timeout [10.0]         s, slcan socket:// and socketcand only: how long
                                       open_bus retries a refused connection (the server may
                                       start after the bridge)
    can.sleep_after_open [0 for socket://, else 2.0]   s, slcan only: the adapter's settle
                                       time after the port opens (python-can's default 2 s)
    can.sync_period [0.005]            s, SYNC and RPDO period = the loop rate
    can.heartbeat_period [0.1]         s, written to each node's 0x1017 (whole ms)
    can.heartbeat_timeout [0.35]       s, the bridge's heartbeat consumer timeout
    can.master_node_id [127]           node id of the bridge's own heartbeat
    can.master_heartbeat_period [0.1]  s, the bridge's heartbeat producer (0: off)
    can.drive_heartbeat_timeout [0.35] s, written to the drives' 0x1016 (0: off)
    can.transition_timeout [0.5]       s, per CiA 402 / NMT bring-up step
    can.feedback_timeout [0.1]         s, a TPDO older than this is stale -> fault
    can.command_timeout [0.1]          s, a command older than this is stale -> safe pretension
    can.sdo_timeout [0.3]              s, per SDO request
    can.safe_ramp_speed [5.0]          rad/s, spring deflection (theta_s - theta_w) rate
                                       towards safe pretension (at most the winch's max_speed)
    can.max_speed [20.0]               rad/s, bus-wide default of can.<winch>.max_speed
    can.eds_dir ['']                   base directory of relative EDS paths
    can.winches                        list of winch names on this bus
    can.<winch>.node_id                CANopen node id of the winch's CiA 402 drive (the only
                                       place of a node id: rig.<winch>.can_node_id is refused)
    can.<winch>.eds                    EDS of the drive (path, or package://<pkg>/<path>: the
                                       package's share/ directory, :func:`resolve_eds_path`)
    can.<winch>.position_scale         rad per count of 0x607A / 0x6064 (non-zero)
    can.<winch>.position_offset [0.0]  rad, shaft angle at count 0
    can.<winch>.drum_angle.{node_id [drive], eds [drive's], index, subindex [0],
                            scale, offset [0.0]}         rad = raw * scale + offset
    can.<winch>.force.{node_id, eds, index, subindex, scale, offset}   N = raw * scale + offset
    can.<winch>.safe_pretension    [the rig's safe pretension]    N, strictly inside
                                   (f_min, f_max)
    can.<winch>.spring_stiffness   [the rig winch's]              N/rad, k_theta_r (J-3 eq. 5)
    can.<winch>.spring_offset      [the rig winch's]              rad, theta_0 (J-3 eq. 7)
    can.<winch>.max_speed [can.max_speed]  rad/s, in (0, 2000]: the fastest the shaft or the
                                   drum can turn. A target moves at most max_speed x
                                   sync_period per cycle; a shaft or drum reading further than
                                   that from the last plausible one is a feedback fault.

The rig file must be loaded with the bus file: the rig is read only through
:func:`reathm_common.rig.rig_from_params` (its checks included), which gives f_min and f_max of
every winch, the safe pretension and the nominal k_theta_r and theta_0; every winch of the bus
must be a cable of the rig.

Every target shaft angle the bridge sends stays inside the force window of its winch: the
static term of J-3 eq. (5), f = k_theta_r (theta_s - theta_w - theta_0), within [f_min, f_max]
at the last plausible drum angle theta_w (:meth:`WinchConfig.target_window_counts`).

Every EDS is loaded and every configured object is checked against it here, so that a wrong
path or an unknown object fails at construction with the key, the node and the object named.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import canopen
from canopen import objectdictionary
from canopen.objectdictionary import ODArray, ODRecord, ODVariable, ObjectDictionary

from reathm_common.params import (
    ParameterError,
    get_float,
    get_int,
    get_positive_float,
    get_str,
    get_str_array,
)
from reathm_common.paths import resolve_file_parameter
from reathm_common.rig import Rig, rig_from_params
from reathm_winch_driver.feedforward import shaft_angle_for_force, spring_force

from . import cia402

__all__ = [
    "ObjectSource",
    "WinchConfig",
    "NodeConfig",
    "BridgeConfig",
    "bridge_config_from_params",
    "rig_force_bounds",
    "resolve_eds_path",
    "load_object_dictionary",
    "plan_transmit_pdos",
    "transmit_objects",
    "find_variable",
    "MAX_PDO_BITS",
    "MAX_SPEED_LIMIT",
    "SLCAN_BITRATES",
    "parse_socket_url",
]

#: The bit rates an slcan adapter can be set to (Lawicel commands S0-S8, S9 = 83.3 kbit/s).
SLCAN_BITRATES = (10_000, 20_000, 50_000, 83_300, 100_000, 125_000, 250_000, 500_000, 750_000,
                  1_000_000)

MAX_PDO_BITS = 64
#: rad/s, the highest can.<winch>.max_speed accepted (about 19,000 rpm).
MAX_SPEED_LIMIT = 2000.0

# Objects a drive's EDS must have for cyclic synchronous position mode over PDOs.
_REQUIRED_DRIVE_OBJECTS = {
    0x1000: "device type",
    0x1017: "producer heartbeat time",
    0x1400: "RPDO 1 communication parameter",
    0x1600: "RPDO 1 mapping parameter",
    0x1800: "TPDO 1 communication parameter",
    0x1A00: "TPDO 1 mapping parameter",
    cia402.CONTROLWORD: "controlword",
    cia402.STATUSWORD: "statusword",
    cia402.MODES_OF_OPERATION: "modes of operation",
    cia402.POSITION_ACTUAL: "position actual value",
    cia402.TARGET_POSITION: "target position",
}


#: Objects of a drive the bridge itself writes or decodes as CiA 402 state: a drum-angle or
#: force source pointed at one of them would read a command word or a mode as a measurement.
_DRIVE_CONTROL_OBJECTS = {
    cia402.CONTROLWORD: "controlword",
    cia402.STATUSWORD: "statusword",
    cia402.MODES_OF_OPERATION: "modes of operation",
    cia402.MODES_OF_OPERATION_DISPLAY: "modes of operation display",
    cia402.TARGET_POSITION: "target position",
}


@dataclass(frozen=True)
class ObjectSource:
    """A scalar signal held by an object of a CANopen node: ``value = raw * scale + offset``."""

    key: str            # dotted parameter prefix, e.g. "can.winch_1.force"
    node_id: int
    index: int
    subindex: int
    scale: float
    offset: float
    bit_length: int

    @property
    def label(self) -> str:
        return f"0x{self.index:04X}:{self.subindex:02X} of node {self.node_id}"

    def to_si(self, raw: float) -> float:
        return raw * self.scale + self.offset


@dataclass(frozen=True)
class WinchConfig:
    """One winch drive of the bus and the signals that describe its state."""

    name: str
    node_id: int
    eds_path: Path
    position_scale: float     # rad per count of 0x607A / 0x6064
    position_offset: float    # rad
    drum_angle: ObjectSource  # theta_w, rad
    force: ObjectSource       # f, N
    safe_pretension: float    # N
    spring_stiffness: float   # k_theta_r, N/rad
    spring_offset: float      # theta_0, rad
    force_min: float          # f_min, N
    force_max: float          # f_max, N
    max_speed: float          # rad/s, fastest shaft or drum motion

    def safe_shaft_angle(self, drum_angle: float) -> float:
        """Shaft angle that holds the safe pretension at the given drum angle: J-3 eq. (7),
        theta_c = theta_w + f_c / k_theta_r + theta_0, with f_c the safe pretension."""
        return shaft_angle_for_force(self.safe_pretension, drum_angle, self.spring_stiffness,
                                     self.spring_offset)

    def spring_force(self, shaft_angle: float, drum_angle: float) -> float:
        """Static clockspring term of J-3 eq. (5): k_theta_r (theta_s - theta_w - theta_0), N."""
        return spring_force(shaft_angle, drum_angle, self.spring_stiffness, self.spring_offset)

    def target_window_counts(self, drum_angle: float) -> tuple[int, int]:
        """The target positions (counts of 0x607A, lowest first) whose spring force at this
        drum angle lies in [f_min, f_max] (J-3 eq. (5), static term), rounded inwards."""
        ends = [(shaft_angle_for_force(force, drum_angle, self.spring_stiffness,
                                       self.spring_offset) - self.position_offset)
                / self.position_scale for force in (self.force_min, self.force_max)]
        low, high = min(ends), max(ends)
        return math.ceil(low - 1e-9), math.floor(high + 1e-9)

    def counts_step(self, speed: float, period: float) -> int:
        """Counts a target may move in one period at ``speed`` (at least one count)."""
        return max(1, int(math.floor(speed * period / abs(self.position_scale))))

    def counts_from_shaft_angle(self, shaft_angle: float) -> int:
        return int(round((shaft_angle - self.position_offset) / self.position_scale))

    def shaft_angle_from_counts(self, counts: int) -> float:
        return counts * self.position_scale + self.position_offset


@dataclass(frozen=True)
class NodeConfig:
    """One CANopen node the bridge talks to: a winch drive or a sensor node."""

    node_id: int
    eds_path: Path
    eds_key: str                 # the parameter the EDS path came from
    drive_of: str | None         # winch name when the node is that winch's drive


@dataclass(frozen=True)
class BridgeConfig:
    interface: str
    channel: str
    bitrate: int
    sync_period: float
    heartbeat_period: float
    heartbeat_timeout: float
    master_node_id: int
    master_heartbeat_period: float
    drive_heartbeat_timeout: float
    transition_timeout: float
    feedback_timeout: float
    command_timeout: float
    sdo_timeout: float
    safe_ramp_speed: float
    winches: tuple[WinchConfig, ...]
    nodes: tuple[NodeConfig, ...]
    #: Parsed EDS of each node id (loaded once, here).
    object_dictionaries: Mapping[int, ObjectDictionary] = field(
        default_factory=dict, compare=False, repr=False)
    connect_timeout: float = 10.0     # s, TCP adapters: retries of a refused connection
    socketcand_host: str = ""         # socketcand: the daemon's host
    socketcand_port: int = 0          # socketcand: the daemon's TCP port
    sleep_after_open: float = 0.0     # s, slcan: the adapter's settle time after opening

    @property
    def winch_names(self) -> tuple[str, ...]:
        return tuple(winch.name for winch in self.winches)

    def winch(self, name: str) -> WinchConfig:
        for winch in self.winches:
            if winch.name == name:
                return winch
        raise KeyError(f"no winch '{name}' on this bus (has {list(self.winch_names)})")

    def node(self, node_id: int) -> NodeConfig:
        for node in self.nodes:
            if node.node_id == node_id:
                return node
        raise KeyError(f"no node {node_id} on this bus")


def parse_socket_url(channel: str, key: str = "can.channel") -> tuple[str, int]:
    """(host, port) of pyserial's ``socket://HOST:PORT`` URL (no options, no path); a
    ParameterError naming ``key`` when it is not one."""
    prefix = "socket://"
    if not channel.startswith(prefix):
        raise ParameterError(key, f"expected socket://HOST:PORT, got {channel!r}")
    rest = channel[len(prefix):]
    host, colon, port_text = rest.rpartition(":")
    if not colon or not host or any(c in rest for c in "/?#@ "):
        raise ParameterError(key, f"expected socket://HOST:PORT (a host, a colon, a port; no "
                                  f"path or options), got {channel!r}")
    if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ParameterError(key, f"the port of {channel!r} must be a number in 1..65535")
    return host, int(port_text)


def _check_channel(interface: str, channel: str, bitrate: int) -> None:
    """What python-can will be asked to open must make sense, named by key, at start-up."""
    if not interface:
        raise ParameterError("can.interface", "must name a python-can interface (socketcan, "
                                              "slcan, virtual, ...)")
    if not channel:
        raise ParameterError("can.channel", f"must not be empty (interface {interface})")
    if interface == "slcan":
        if "://" in channel:
            parse_socket_url(channel)
        elif not (channel.startswith("/dev/") or channel.upper().startswith("COM")):
            raise ParameterError("can.channel", "an slcan channel is a serial device (/dev/..., "
                                                f"COMn) or socket://HOST:PORT, got {channel!r}")
        if bitrate not in SLCAN_BITRATES:
            raise ParameterError("can.bitrate", f"slcan adapters run at one of "
                                                f"{list(SLCAN_BITRATES)} bit/s, got {bitrate}")
    elif channel.startswith("socket://"):
        raise ParameterError("can.channel", f"a socket:// channel needs can.interface slcan, "
                                            f"not {interface!r}")


def resolve_eds_path(value: str, key: str, eds_dir: str = "") -> Path:
    """Turn an EDS parameter into a path: absolute, ``package://<package>/<file>``
    (:func:`reathm_common.paths.resolve_package_url`), or relative to ``can.eds_dir`` (else to
    the working directory)."""
    return resolve_file_parameter(value, key, eds_dir)


def load_object_dictionary(path: Path, node_id: int, key: str) -> ObjectDictionary:
    """Parse an EDS for one node id, with an error naming the key and the path."""
    if not path.is_file():
        raise ParameterError(key, f"EDS file not found: {path}")
    try:
        dictionary = canopen.import_od(str(path), node_id)
    except Exception as error:  # configparser, ValueError, KeyError: all mean a bad file
        raise ParameterError(key, f"cannot read EDS {path}: {type(error).__name__}: {error}") \
            from None
    if 0x1000 not in dictionary:
        raise ParameterError(key, f"EDS {path} has no device type object 0x1000: not an EDS?")
    return dictionary


def find_variable(dictionary: ObjectDictionary, index: int, subindex: int) -> ODVariable | None:
    """The variable at index:subindex of an object dictionary, or None."""
    if index not in dictionary:
        return None
    entry = dictionary[index]
    if isinstance(entry, (ODRecord, ODArray)):
        return entry[subindex] if subindex in entry else None
    return entry if subindex == 0 else None


def _object_source(params: Mapping[str, Any], prefix: str, winch: str, drive_node_id: int,
                   drive_eds_key: str, eds_dir: str,
                   dictionaries: dict[int, ObjectDictionary],
                   node_eds: dict[int, tuple[Path, str]]) -> ObjectSource:
    node_id = get_int(params, f"{prefix}.node_id", drive_node_id, minimum=1, maximum=127)
    if node_id == drive_node_id:
        eds_key = drive_eds_key
    else:
        eds_key = f"{prefix}.eds"
        path = resolve_eds_path(get_str(params, eds_key), eds_key, eds_dir)
        if node_id in node_eds:
            known_path, known_key = node_eds[node_id]
            if known_path != path:
                raise ParameterError(eds_key, f"node {node_id} already has EDS {known_path} "
                                              f"(from '{known_key}'), got {path}")
        else:
            node_eds[node_id] = (path, eds_key)
            dictionaries[node_id] = load_object_dictionary(path, node_id, eds_key)
    dictionary = dictionaries[node_id]
    path = node_eds[node_id][0]
    index = get_int(params, f"{prefix}.index", minimum=0x1000, maximum=0xFFFF)
    subindex = get_int(params, f"{prefix}.subindex", 0, minimum=0, maximum=0xFF)
    where = f"object 0x{index:04X}:{subindex:02X} of node {node_id} ({winch})"
    if node_id == drive_node_id and index in _DRIVE_CONTROL_OBJECTS:
        raise ParameterError(f"{prefix}.index", f"{where} is the drive's "
                                                f"{_DRIVE_CONTROL_OBJECTS[index]}, not a "
                                                f"measurement")
    variable = find_variable(dictionary, index, subindex)
    if variable is None:
        key = f"{prefix}.index" if index not in dictionary else f"{prefix}.subindex"
        raise ParameterError(key, f"{where} is not in the EDS {path}")
    if variable.data_type not in objectdictionary.NUMBER_TYPES:
        raise ParameterError(f"{prefix}.index", f"{where} is not a number (data type "
                                                f"0x{variable.data_type:X}) in the EDS {path}")
    if not variable.readable or not variable.pdo_mappable:
        raise ParameterError(f"{prefix}.index", f"{where} must be readable and PDO-mappable, "
                                                f"the EDS {path} says access "
                                                f"'{variable.access_type}'"
                                                f", PDOMapping={int(variable.pdo_mappable)}")
    scale = get_float(params, f"{prefix}.scale")
    if scale == 0.0:
        raise ParameterError(f"{prefix}.scale", "must not be 0")
    return ObjectSource(key=prefix, node_id=node_id, index=index, subindex=subindex, scale=scale,
                        offset=get_float(params, f"{prefix}.offset", 0.0),
                        bit_length=len(variable))


def rig_force_bounds(rig: Rig, names: list[str] | tuple[str, ...]
                     ) -> dict[str, tuple[float, float]]:
    """(f_min, f_max) of each winch of the bus, N, from the rig (read and checked by
    :func:`reathm_common.rig.rig_from_params`: 0 < f_min < f_max). Every winch of the bus must
    be a cable of the rig."""
    bounds = {}
    for name in names:
        if name not in rig.cable_names:
            raise ParameterError("can.winches", f"winch '{name}' is not a cable of rig "
                                                f"'{rig.name}' (has {list(rig.cable_names)})")
        index = rig.cable_names.index(name)
        bounds[name] = (float(rig.force_min[index]), float(rig.force_max[index]))
    return bounds


def _refuse_rig_node_ids(params: Mapping[str, Any]) -> None:
    """The CAN node id of a drive is ``can.<winch>.node_id`` only: the former rig key is
    refused, naming its replacement, so that two files cannot disagree about it."""
    for key in sorted(params):
        if key.startswith("rig.") and key.endswith(".can_node_id"):
            winch = key[len("rig."):-len(".can_node_id")]
            raise ParameterError(key, f"no longer read: the node id of a drive is "
                                      f"can.{winch}.node_id, in the bus file (config/can/*.yaml)"
                                      "; remove it from the rig file")


def _first_present(params: Mapping[str, Any], keys: list[str]) -> str:
    for key in keys:
        if key in params:
            return key
    return keys[-1]


def plan_transmit_pdos(objects: list[tuple[int, int, int]], available: int,
                       node_id: int, key: str) -> list[list[tuple[int, int, int]]]:
    """Pack (index, subindex, bit length) objects, in order, into at most ``available`` TPDOs
    of at most 64 bits each."""
    plan: list[list[tuple[int, int, int]]] = []
    for entry in objects:
        if not plan or sum(bits for _, _, bits in plan[-1]) + entry[2] > MAX_PDO_BITS:
            plan.append([])
        plan[-1].append(entry)
    if len(plan) > available:
        names = ", ".join(f"0x{index:04X}:{sub:02X}" for index, sub, _ in objects)
        raise ParameterError(key, f"node {node_id} would need {len(plan)} TPDOs for {names} "
                                  f"but its EDS has {available}")
    return plan


def _count_pdos(dictionary: ObjectDictionary, communication_base: int) -> int:
    count = 0
    while communication_base + count in dictionary and count < 512:
        count += 1
    return count


def bridge_config_from_params(params: Mapping[str, Any]) -> BridgeConfig:
    """Build and validate the bridge configuration (see the module docstring for the keys)."""
    sync_period = get_float(params, "can.sync_period", 0.005, minimum=0.0005, maximum=1.0)
    heartbeat_period = get_float(params, "can.heartbeat_period", 0.1, minimum=0.001, maximum=65.0)
    if abs(heartbeat_period * 1000.0 - round(heartbeat_period * 1000.0)) > 1e-6:
        raise ParameterError("can.heartbeat_period", "must be a whole number of milliseconds "
                                                     f"(0x1017 is in ms), got {heartbeat_period}")
    heartbeat_timeout = get_positive_float(params, "can.heartbeat_timeout", 0.35)
    if heartbeat_timeout <= heartbeat_period:
        raise ParameterError("can.heartbeat_timeout",
                             f"must exceed can.heartbeat_period ({heartbeat_period}), "
                             f"got {heartbeat_timeout}")
    master_heartbeat_period = get_float(params, "can.master_heartbeat_period", 0.1,
                                        minimum=0.0, maximum=65.0)
    drive_heartbeat_timeout = get_float(params, "can.drive_heartbeat_timeout", 0.35,
                                        minimum=0.0, maximum=65.0)
    if drive_heartbeat_timeout > 0.0 and drive_heartbeat_timeout <= master_heartbeat_period:
        raise ParameterError("can.drive_heartbeat_timeout",
                             f"must exceed can.master_heartbeat_period ({master_heartbeat_period})"
                             f", got {drive_heartbeat_timeout}")
    if drive_heartbeat_timeout > 0.0 and master_heartbeat_period == 0.0:
        raise ParameterError("can.drive_heartbeat_timeout",
                             "needs can.master_heartbeat_period > 0 (the drives would consume a "
                             "heartbeat that is never sent)")
    feedback_timeout = get_positive_float(params, "can.feedback_timeout", 0.1)
    if feedback_timeout <= sync_period:
        raise ParameterError("can.feedback_timeout",
                             f"must exceed can.sync_period ({sync_period}), "
                             f"got {feedback_timeout}")
    command_timeout = get_positive_float(params, "can.command_timeout", 0.1)
    eds_dir = params.get("can.eds_dir", "") or ""
    if not isinstance(eds_dir, str):
        raise ParameterError("can.eds_dir", f"expected a directory path, got {eds_dir!r}")
    master_node_id = get_int(params, "can.master_node_id", 127, minimum=1, maximum=127)

    safe_ramp_speed = get_positive_float(params, "can.safe_ramp_speed", 5.0)
    names = get_str_array(params, "can.winches", min_length=1)
    _refuse_rig_node_ids(params)
    rig = rig_from_params(params)
    force_bounds = rig_force_bounds(rig, names)
    dictionaries: dict[int, ObjectDictionary] = {}
    node_eds: dict[int, tuple[Path, str]] = {}
    drive_nodes: dict[int, str] = {}
    winches: list[WinchConfig] = []
    for name in names:
        prefix = f"can.{name}"
        node_id = get_int(params, f"{prefix}.node_id", minimum=1, maximum=127)
        if node_id in drive_nodes:
            raise ParameterError(f"{prefix}.node_id",
                                 f"node {node_id} is already the drive of {drive_nodes[node_id]}")
        if node_id in node_eds:
            raise ParameterError(f"{prefix}.node_id",
                                 f"node {node_id} is already a sensor node "
                                 f"('{node_eds[node_id][1]}')")
        drive_nodes[node_id] = name
        eds_key = f"{prefix}.eds"
        eds_path = resolve_eds_path(get_str(params, eds_key), eds_key, eds_dir)
        dictionary = load_object_dictionary(eds_path, node_id, eds_key)
        for index, what in _REQUIRED_DRIVE_OBJECTS.items():
            if index not in dictionary:
                raise ParameterError(eds_key, f"EDS {eds_path} of {name} (node {node_id}) has "
                                              f"no 0x{index:04X} {what}, needed for cyclic "
                                              "synchronous position mode")
        dictionaries[node_id] = dictionary
        node_eds[node_id] = (eds_path, eds_key)
        position_scale = get_float(params, f"{prefix}.position_scale")
        if position_scale == 0.0:
            raise ParameterError(f"{prefix}.position_scale", "must not be 0")
        drum = _object_source(params, f"{prefix}.drum_angle", name, node_id, eds_key, eds_dir,
                              dictionaries, node_eds)
        force = _object_source(params, f"{prefix}.force", name, node_id, eds_key, eds_dir,
                               dictionaries, node_eds)
        rig_winch = rig.winch(name)
        pretension_key = f"{prefix}.safe_pretension"
        force_min, force_max = force_bounds[name]
        safe_pretension = get_positive_float(params, pretension_key, rig.safe_pretension)
        if not force_min < safe_pretension < force_max:
            raise ParameterError(pretension_key if pretension_key in params
                                 else "rig.safe_pretension",
                                 f"{safe_pretension:g} N must lie strictly inside (f_min, f_max) "
                                 f"= ({force_min:g}, {force_max:g}) N of {name} (rig.force_min, "
                                 "rig.force_max): safe pretension is held inside the bounds")
        spring_stiffness = get_positive_float(params, f"{prefix}.spring_stiffness",
                                              rig_winch.spring_stiffness)
        speed_key = _first_present(params, [f"{prefix}.max_speed", "can.max_speed"])
        max_speed = get_float(params, speed_key, 20.0, minimum=0.0, maximum=MAX_SPEED_LIMIT)
        if max_speed <= 0.0:
            raise ParameterError(speed_key, f"must be > 0 rad/s, got {max_speed}")
        if max_speed * sync_period < abs(position_scale):
            raise ParameterError(speed_key, f"{max_speed} rad/s moves less than one count "
                                            f"({abs(position_scale):g} rad) per SYNC period")
        if safe_ramp_speed > max_speed:
            raise ParameterError("can.safe_ramp_speed",
                                 f"{safe_ramp_speed} rad/s exceeds {speed_key} = {max_speed} "
                                 "rad/s, the fastest the drive moves")
        if safe_ramp_speed * sync_period < abs(position_scale):
            raise ParameterError("can.safe_ramp_speed",
                                 f"{safe_ramp_speed} rad/s moves less than one count of {name} "
                                 f"({abs(position_scale):g} rad) per SYNC period")
        window = (force_max - force_min) / spring_stiffness
        if window < 4.0 * abs(position_scale):
            raise ParameterError(f"{prefix}.position_scale",
                                 f"{abs(position_scale):g} rad per count is too coarse for the "
                                 f"force window of {window:g} rad ((f_max - f_min) / k_theta_r)")
        winches.append(WinchConfig(
            name=name, node_id=node_id, eds_path=eds_path, position_scale=position_scale,
            position_offset=get_float(params, f"{prefix}.position_offset", 0.0),
            drum_angle=drum, force=force,
            safe_pretension=safe_pretension,
            spring_stiffness=spring_stiffness,
            spring_offset=get_float(params, f"{prefix}.spring_offset",
                                    rig_winch.spring_offset),
            force_min=force_min, force_max=force_max, max_speed=max_speed))
    for node_id, (_, key) in node_eds.items():
        if node_id == master_node_id:
            raise ParameterError("can.master_node_id",
                                 f"node {master_node_id} is used by '{key}'")
    nodes = tuple(NodeConfig(node_id=node_id, eds_path=path, eds_key=key,
                             drive_of=drive_nodes.get(node_id))
                  for node_id, (path, key) in sorted(node_eds.items()))
    # Every node's TPDOs must hold what the bridge will map there.
    for node in nodes:
        objects = transmit_objects(node.node_id, node.drive_of, winches,
                                   dictionaries[node.node_id])
        plan_transmit_pdos(objects, _count_pdos(dictionaries[node.node_id], 0x1800),
                           node.node_id, node.eds_key)
    interface = get_str(params, "can.interface", "socketcan")
    channel = str(get_str(params, "can.channel", "can0"))
    bitrate = get_int(params, "can.bitrate", 1_000_000, minimum=10_000, maximum=1_000_000)
    _check_channel(interface, channel, bitrate)
    socketcand_host, socketcand_port = "", 0
    if interface == "socketcand":
        socketcand_host = get_str(params, "can.socketcand.host")
        if any(c.isspace() or c in "/:" for c in socketcand_host):
            raise ParameterError("can.socketcand.host", f"expected a host name or IPv4 "
                                                        f"address, got {socketcand_host!r}")
        socketcand_port = get_int(params, "can.socketcand.port", 29536, minimum=1,
                                  maximum=65535)
        if any(c.isspace() or c in "<>" for c in channel):
            raise ParameterError("can.channel", f"the socketcand bus name must be one word, "
                                                f"got {channel!r}")
    over_socket = channel.startswith("socket://")
    return BridgeConfig(
        interface=interface,
        channel=channel,
        bitrate=bitrate,
        connect_timeout=get_float(params, "can.connect_timeout", 10.0, minimum=0.0,
                                  maximum=300.0),
        socketcand_host=socketcand_host,
        socketcand_port=socketcand_port,
        sleep_after_open=get_float(params, "can.sleep_after_open",
                                   0.0 if over_socket else 2.0, minimum=0.0, maximum=10.0),
        sync_period=sync_period,
        heartbeat_period=heartbeat_period,
        heartbeat_timeout=heartbeat_timeout,
        master_node_id=master_node_id,
        master_heartbeat_period=master_heartbeat_period,
        drive_heartbeat_timeout=drive_heartbeat_timeout,
        transition_timeout=get_positive_float(params, "can.transition_timeout", 0.5),
        feedback_timeout=feedback_timeout,
        command_timeout=command_timeout,
        sdo_timeout=get_positive_float(params, "can.sdo_timeout", 0.3),
        safe_ramp_speed=safe_ramp_speed,
        winches=tuple(winches),
        nodes=nodes,
        object_dictionaries=dict(dictionaries),
    )


def transmit_objects(node_id: int, drive_of: str | None, winches: list[WinchConfig] | tuple,
                     dictionary: ObjectDictionary) -> list[tuple[int, int, int]]:
    """What the bridge maps into the TPDOs of one node, in order: statusword and position
    actual first on a drive, then every configured signal held by the node (once each)."""
    objects: list[tuple[int, int, int]] = []
    if drive_of is not None:
        for index in (cia402.STATUSWORD, cia402.POSITION_ACTUAL):
            objects.append((index, 0, len(dictionary[index])))
    for winch in winches:
        for source in (winch.drum_angle, winch.force):
            entry = (source.index, source.subindex, source.bit_length)
            if source.node_id == node_id and entry not in objects:
                objects.append(entry)
    return objects
