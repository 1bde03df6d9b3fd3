"""The loop's messages as the bytes DDS carries: CDR encode and decode in plain Python.

rclpy turns every received message into a Python object field by field through the message
classes' property setters, and every published one back: on this 2-core machine a
PoseStamped costs 24 us to deserialize and 16 us to build and serialize, a WinchCommand 12 and
10 us (``bench/wire.py``, best of five), and a 200 Hz loop moves about forty such messages per
5 ms cycle.
The loop nodes subscribe with ``raw=True`` and publish bytes (rclpy's ``publish`` takes a
serialized message as it is) through the codecs here instead, a few microseconds each.

The encoding is the one rmw_fastrtps gives every ROS 2 message: a 4-byte encapsulation header
``00 01 00 00`` (CDR, little endian), then the fields in declaration order in plain CDR
(OMG DDS-XTypes 1.3, 7.4.3.5, XCDR version 1): each primitive aligned to its own size
(doubles to 8) counted from the first byte after the header; a string as its uint32 length
including the terminating NUL, its UTF-8 bytes and the NUL; a sequence as its uint32 count,
then its elements (no alignment for an empty one, as Fast CDR writes it); nested structures
inline. The padding bytes are written as zeros (Fast CDR leaves whatever was in its buffer).

The decoders return named tuples with the field names of the ROS messages
(``message.header.stamp.sec``, ``message.pose.position.x``, ``message.forces``), so node code
reads a decoded message as it would read rclpy's; only the messages of the loop are here
(``test/test_common_wire.py`` checks each against rclpy's own serialization and against
rosbags' CDR). A decoder raises :class:`WireError` for bytes that do not hold its message.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple, Protocol

__all__ = [
    "WireError", "Stamp", "Header", "Point", "Quaternion", "Pose", "PoseStamped",
    "Vector3", "Wrench", "WrenchStamped", "CableForces", "WinchCommand", "WinchState",
    "header", "decode_pose_stamped", "decode_wrench_stamped", "decode_cable_forces",
    "decode_winch_command", "decode_winch_state", "encode_pose_stamped",
    "encode_wrench_stamped", "encode_cable_forces", "encode_winch_command",
    "encode_winch_state", "encode_winch_controller_state", "encode_allocation_status",
]

#: CDR, little endian (the encapsulation identifier CDR_LE), no options.
ENCAPSULATION = b"\x00\x01\x00\x00"
_BODY = len(ENCAPSULATION)   # offsets below are into the whole buffer; alignment is not

_STAMP_AND_LENGTH = struct.Struct("<iII")   # stamp.sec, stamp.nanosec, len(frame_id) + 1
_UINT32 = struct.Struct("<I")
_SEVEN_DOUBLES = struct.Struct("<7d")
_SIX_DOUBLES = struct.Struct("<6d")
_COMMAND = struct.Struct("<2d?")            # shaft_angle, target_force, safe_mode
_STATE = struct.Struct("<4d?")              # shaft, drum, drum velocity, force, fault
_ZEROS = bytes(8)


class WireError(ValueError):
    """Bytes that do not hold the message their topic carries."""


class Stamp(NamedTuple):
    sec: int
    nanosec: int


class Header(NamedTuple):
    stamp: Stamp
    frame_id: str


class Point(NamedTuple):
    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    x: float
    y: float
    z: float
    w: float


class Pose(NamedTuple):
    position: Point
    orientation: Quaternion


class PoseStamped(NamedTuple):
    header: Header
    pose: Pose


class Vector3(NamedTuple):
    x: float
    y: float
    z: float


class Wrench(NamedTuple):
    force: Vector3
    torque: Vector3


class WrenchStamped(NamedTuple):
    header: Header
    wrench: Wrench


class CableForces(NamedTuple):
    header: Header
    cable_names: tuple[str, ...]
    forces: tuple[float, ...]


class WinchCommand(NamedTuple):
    header: Header
    shaft_angle: float
    target_force: float
    safe_mode: bool


class WinchState(NamedTuple):
    header: Header
    shaft_angle: float
    drum_angle: float
    drum_velocity: float
    force: float
    fault: bool
    drive_state: str


class _StampLike(Protocol):
    sec: int
    nanosec: int


class _HeaderLike(Protocol):
    """A std_msgs/Header: this module's :class:`Header` or rclpy's."""
    stamp: _StampLike
    frame_id: str


def header(seconds: float, frame_id: str) -> Header:
    """The header of a message stamped ``seconds`` (ROS time, s) in frame ``frame_id``."""
    whole = int(seconds // 1)
    nanoseconds = int(round((seconds - whole) * 1e9))
    if nanoseconds >= 1_000_000_000:
        whole, nanoseconds = whole + 1, nanoseconds - 1_000_000_000
    return Header(Stamp(whole, nanoseconds), frame_id)


# --- primitives ------------------------------------------------------------------------------

def _padding(offset: int, size: int) -> int:
    """Bytes to skip at buffer ``offset`` for a primitive of ``size`` bytes."""
    return -(offset - _BODY) % size


def _read_string(data: bytes, offset: int) -> tuple[str, int]:
    offset += _padding(offset, 4)
    if offset + 4 > len(data):
        raise WireError(f"{len(data)} bytes end where a string's length is due")
    (length,) = _UINT32.unpack_from(data, offset)
    start = offset + 4
    end = start + length
    if length == 0 or end > len(data) or data[end - 1] != 0:
        raise WireError("a string without its terminating NUL")
    try:
        return str(data[start:end - 1], "utf-8"), end
    except UnicodeDecodeError as error:
        raise WireError(f"a string that is not UTF-8 ({error.reason})") from None


def _read_header(data: bytes) -> tuple[Header, int]:
    if len(data) < _BODY + _STAMP_AND_LENGTH.size or data[:2] != ENCAPSULATION[:2]:
        raise WireError(f"not a little-endian CDR message ({len(data)} bytes, "
                        f"header {data[:4].hex(' ')})")
    sec, nanosec, _ = _STAMP_AND_LENGTH.unpack_from(data, _BODY)
    frame_id, offset = _read_string(data, _BODY + 8)
    return Header(Stamp(sec, nanosec), frame_id), offset


def _string_bytes(text: str, offset: int) -> tuple[bytes, int]:
    """A string written at ``offset`` (alignment padding included) and the offset after it."""
    encoded = text.encode()
    pad = _padding(offset, 4)
    chunk = _ZEROS[:pad] + _UINT32.pack(len(encoded) + 1) + encoded + b"\x00"
    return chunk, offset + len(chunk)


def _header_bytes(message_header: _HeaderLike) -> tuple[bytes, int]:
    """Encapsulation and header, and the buffer offset after them."""
    encoded = message_header.frame_id.encode()
    stamp = message_header.stamp
    chunk = (ENCAPSULATION + _STAMP_AND_LENGTH.pack(stamp.sec, stamp.nanosec, len(encoded) + 1)
             + encoded + b"\x00")
    return chunk, len(chunk)


def _aligned(chunk: bytes, offset: int, size: int) -> tuple[bytes, int]:
    """``chunk`` (primitives of ``size`` bytes, the first aligned) placed at ``offset``."""
    pad = _padding(offset, size)
    return _ZEROS[:pad] + chunk, offset + pad + len(chunk)


def _doubles_sequence(values: Sequence[float], offset: int) -> tuple[bytes, int]:
    count = len(values)
    pad = _padding(offset, 4)
    head = _ZEROS[:pad] + _UINT32.pack(count)
    offset += len(head)
    if not count:
        return head, offset
    body, offset = _aligned(struct.pack(f"<{count}d", *values), offset, 8)
    return head + body, offset


def _strings_sequence(values: Sequence[str], offset: int) -> tuple[bytes, int]:
    pad = _padding(offset, 4)
    parts = [_ZEROS[:pad], _UINT32.pack(len(values))]
    offset += pad + 4
    for text in values:
        chunk, offset = _string_bytes(text, offset)
        parts.append(chunk)
    return b"".join(parts), offset


def _unpack(layout: struct.Struct, data: bytes, offset: int, what: str) -> tuple:
    if offset + layout.size > len(data):
        raise WireError(f"{what}: {len(data)} bytes, too short")
    return layout.unpack_from(data, offset)


# --- decoders --------------------------------------------------------------------------------

def decode_pose_stamped(data: bytes) -> PoseStamped:
    """geometry_msgs/PoseStamped."""
    message_header, offset = _read_header(data)
    offset += _padding(offset, 8)
    x, y, z, qx, qy, qz, qw = _unpack(_SEVEN_DOUBLES, data, offset, "PoseStamped")
    return PoseStamped(message_header, Pose(Point(x, y, z), Quaternion(qx, qy, qz, qw)))


def decode_wrench_stamped(data: bytes) -> WrenchStamped:
    """geometry_msgs/WrenchStamped."""
    message_header, offset = _read_header(data)
    offset += _padding(offset, 8)
    fx, fy, fz, mx, my, mz = _unpack(_SIX_DOUBLES, data, offset, "WrenchStamped")
    return WrenchStamped(message_header, Wrench(Vector3(fx, fy, fz), Vector3(mx, my, mz)))


def decode_cable_forces(data: bytes) -> CableForces:
    """reathm_msgs/CableForces."""
    message_header, offset = _read_header(data)
    offset += _padding(offset, 4)
    (count,) = _unpack(_UINT32, data, offset, "CableForces")
    offset += 4
    names = []
    for _ in range(count):
        name, offset = _read_string(data, offset)
        names.append(name)
    offset += _padding(offset, 4)
    (force_count,) = _unpack(_UINT32, data, offset, "CableForces")
    offset += 4
    if force_count:
        offset += _padding(offset, 8)
    end = offset + 8 * force_count
    if end > len(data):
        raise WireError(f"CableForces: {force_count} forces in {len(data)} bytes")
    forces = struct.unpack_from(f"<{force_count}d", data, offset)
    return CableForces(message_header, tuple(names), forces)


def decode_winch_command(data: bytes) -> WinchCommand:
    """reathm_msgs/WinchCommand."""
    message_header, offset = _read_header(data)
    offset += _padding(offset, 8)
    shaft_angle, target_force, safe_mode = _unpack(_COMMAND, data, offset, "WinchCommand")
    return WinchCommand(message_header, shaft_angle, target_force, safe_mode)


def decode_winch_state(data: bytes) -> WinchState:
    """reathm_msgs/WinchState."""
    message_header, offset = _read_header(data)
    offset += _padding(offset, 8)
    shaft, drum, drum_velocity, force, fault = _unpack(_STATE, data, offset, "WinchState")
    drive_state, _ = _read_string(data, offset + _STATE.size)
    return WinchState(message_header, shaft, drum, drum_velocity, force, fault, drive_state)


# --- encoders --------------------------------------------------------------------------------

def encode_pose_stamped(message_header: _HeaderLike, position: Sequence[float],
                        orientation: Sequence[float]) -> bytes:
    """geometry_msgs/PoseStamped: ``position`` (x, y, z), ``orientation`` (x, y, z, w)."""
    head, offset = _header_bytes(message_header)
    body, _ = _aligned(_SEVEN_DOUBLES.pack(*position, *orientation), offset, 8)
    return head + body


def encode_wrench_stamped(message_header: _HeaderLike, wrench: Sequence[float]) -> bytes:
    """geometry_msgs/WrenchStamped: ``wrench`` = (Fx, Fy, Fz, Mx, My, Mz)."""
    head, offset = _header_bytes(message_header)
    body, _ = _aligned(_SIX_DOUBLES.pack(*wrench), offset, 8)
    return head + body


def encode_cable_forces(message_header: _HeaderLike, cable_names: Sequence[str],
                        forces: Sequence[float]) -> bytes:
    """reathm_msgs/CableForces."""
    head, offset = _header_bytes(message_header)
    names, offset = _strings_sequence(cable_names, offset)
    values, _ = _doubles_sequence(forces, offset)
    return head + names + values


def encode_winch_command(message_header: _HeaderLike, shaft_angle: float, target_force: float,
                         safe_mode: bool) -> bytes:
    """reathm_msgs/WinchCommand."""
    head, offset = _header_bytes(message_header)
    body, _ = _aligned(_COMMAND.pack(shaft_angle, target_force, safe_mode), offset, 8)
    return head + body


def encode_winch_state(message_header: _HeaderLike, shaft_angle: float, drum_angle: float,
                       drum_velocity: float, force: float, fault: bool,
                       drive_state: str) -> bytes:
    """reathm_msgs/WinchState."""
    head, offset = _header_bytes(message_header)
    body, offset = _aligned(_STATE.pack(shaft_angle, drum_angle, drum_velocity, force, fault),
                            offset, 8)
    text, _ = _string_bytes(drive_state, offset)
    return head + body + text


def encode_winch_controller_state(
        message_header: _HeaderLike, controller: str, target_force: float,
        measured_force: float, force_error: float, shaft_angle_command: float,
        spring_stiffness: float, spring_offset: float, prediction_horizon: float,
        model_coefficients: Sequence[float], safe_mode: bool, reason: str) -> bytes:
    """reathm_msgs/WinchControllerState."""
    head, offset = _header_bytes(message_header)
    name, offset = _string_bytes(controller, offset)
    figures, offset = _aligned(_SEVEN_DOUBLES.pack(
        target_force, measured_force, force_error, shaft_angle_command, spring_stiffness,
        spring_offset, prediction_horizon), offset, 8)
    coefficients, offset = _doubles_sequence(model_coefficients, offset)
    text, _ = _string_bytes(reason, offset + 1)
    return head + name + figures + coefficients + (b"\x01" if safe_mode else b"\x00") + text


def encode_allocation_status(
        message_header: _HeaderLike, feasible: bool, slack_active: bool, converged: bool,
        fallback: bool, iterations: int, solve_time: float, cost: float,
        dof_names: Sequence[str], load_reference: Sequence[float],
        load_error: Sequence[float], message: str) -> bytes:
    """reathm_msgs/AllocationStatus."""
    head, offset = _header_bytes(message_header)
    flags = bytes((bool(feasible), bool(slack_active), bool(converged), bool(fallback)))
    offset += len(flags)
    count, offset = _aligned(_UINT32.pack(iterations), offset, 4)
    figures, offset = _aligned(struct.pack("<2d", solve_time, cost), offset, 8)
    names, offset = _strings_sequence(dof_names, offset)
    reference, offset = _doubles_sequence(load_reference, offset)
    error, offset = _doubles_sequence(load_error, offset)
    text, _ = _string_bytes(message, offset)
    return head + flags + count + figures + names + reference + error + text
