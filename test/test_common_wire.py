"""reathm_common.wire: the loop's CDR codecs against rosbags' CDR (ROS-free) and rclpy's own
serialization (DDS tier): every field survives both ways, for frame ids of every length mod 8
(the alignment cases), empty and full sequences, NaN and extreme values; bad bytes are refused."""
from __future__ import annotations

import math

import numpy as np
import pytest

from reathm_bringup.bagtypes import reathm_typestore
from reathm_common import wire

STORE = reathm_typestore()
RNG = np.random.default_rng(20261218)
FRAMES = ["", "a", "ab", "basin", "winch_1", "winch_12", "a_longer_frame_id", "ø-unicode"]


def _types(name):
    return STORE.types[name]


def _header(frame_id, sec=1797619520, nanosec=123456789):
    Time = _types("builtin_interfaces/msg/Time")
    Header = _types("std_msgs/msg/Header")
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id)


def _numbers(count):
    values = RNG.normal(0.0, 1e3, count)
    values[0] = math.nan if count > 2 else values[0]
    return [float(v) for v in values]


def _same(a, b):
    return (math.isnan(a) and math.isnan(b)) or a == b


@pytest.mark.parametrize("frame_id", FRAMES)
def test_pose_stamped_both_ways(frame_id):
    values = _numbers(7)
    encoded = wire.encode_pose_stamped(wire.header(1797619520.25, frame_id), values[:3],
                                       values[3:])
    message = STORE.deserialize_cdr(encoded, "geometry_msgs/msg/PoseStamped")
    position, orientation = message.pose.position, message.pose.orientation
    got = [position.x, position.y, position.z, orientation.x, orientation.y, orientation.z,
           orientation.w]
    assert all(_same(a, b) for a, b in zip(got, values))
    assert (message.header.stamp.sec, message.header.stamp.nanosec) == (1797619520, 250000000)
    assert message.header.frame_id == frame_id
    decoded = wire.decode_pose_stamped(STORE.serialize_cdr(message,
                                                           "geometry_msgs/msg/PoseStamped"))
    assert decoded.header == wire.Header(wire.Stamp(1797619520, 250000000), frame_id)
    assert all(_same(a, b) for a, b in zip(decoded.pose.position + decoded.pose.orientation,
                                           values))


@pytest.mark.parametrize("frame_id", FRAMES)
def test_wrench_and_command_and_state_both_ways(frame_id):
    wrench = _numbers(6)
    encoded = wire.encode_wrench_stamped(_header(frame_id), wrench)
    message = STORE.deserialize_cdr(encoded, "geometry_msgs/msg/WrenchStamped")
    assert all(_same(a, b) for a, b in zip(
        [message.wrench.force.x, message.wrench.force.y, message.wrench.force.z,
         message.wrench.torque.x, message.wrench.torque.y, message.wrench.torque.z], wrench))
    decoded = wire.decode_wrench_stamped(encoded)
    assert all(_same(a, b) for a, b in zip(decoded.wrench.force + decoded.wrench.torque, wrench))
    assert decoded.header.frame_id == frame_id

    Command = _types("reathm_msgs/msg/WinchCommand")
    command = Command(header=_header(frame_id, 3, 4), shaft_angle=-1e300, target_force=12.5,
                      safe_mode=True)
    raw = STORE.serialize_cdr(command, "reathm_msgs/msg/WinchCommand")
    assert wire.decode_winch_command(raw) == wire.WinchCommand(
        wire.Header(wire.Stamp(3, 4), frame_id), -1e300, 12.5, True)
    back = STORE.deserialize_cdr(wire.encode_winch_command(_header(frame_id, 3, 4), -1e300, 12.5,
                                                           True), "reathm_msgs/msg/WinchCommand")
    assert (back.shaft_angle, back.target_force, back.safe_mode) == (-1e300, 12.5, True)

    for drive_state in ("", "SIMULATED", "OPERATION_ENABLED"):
        encoded = wire.encode_winch_state(_header(frame_id), 1.0, -2.0, 3.5, 40.0, True,
                                          drive_state)
        state = STORE.deserialize_cdr(encoded, "reathm_msgs/msg/WinchState")
        assert (state.shaft_angle, state.drum_angle, state.drum_velocity, state.force,
                state.fault, state.drive_state) == (1.0, -2.0, 3.5, 40.0, True, drive_state)
        assert wire.decode_winch_state(encoded)[1:] == (1.0, -2.0, 3.5, 40.0, True, drive_state)


@pytest.mark.parametrize("frame_id", FRAMES)
@pytest.mark.parametrize("names", [[], ["winch_1"], ["winch_1", "w2", "winch_three", "4"]])
def test_cable_forces_both_ways(frame_id, names):
    forces = [float(v) for v in RNG.uniform(1.0, 50.0, len(names))]
    encoded = wire.encode_cable_forces(_header(frame_id), names, forces)
    message = STORE.deserialize_cdr(encoded, "reathm_msgs/msg/CableForces")
    assert list(message.cable_names) == names and list(message.forces) == forces
    CableForces = _types("reathm_msgs/msg/CableForces")
    raw = STORE.serialize_cdr(CableForces(header=_header(frame_id), cable_names=names,
                                          forces=np.array(forces)), "reathm_msgs/msg/CableForces")
    decoded = wire.decode_cable_forces(raw)
    assert decoded.cable_names == tuple(names) and decoded.forces == tuple(forces)
    assert decoded.header.frame_id == frame_id


@pytest.mark.parametrize("frame_id", FRAMES)
@pytest.mark.parametrize("coefficients", [[], [0.5], [1.0, -2.0, 3.0, 4.0]])
def test_controller_state_and_allocation_status_encode(frame_id, coefficients):
    encoded = wire.encode_winch_controller_state(
        _header(frame_id), "model_correcting"[:len(frame_id) + 3], 10.0, 11.0, 1.0, 0.25, 80.0,
        0.125, 0.015, coefficients, True, "stale" * (len(frame_id) % 3))
    state = STORE.deserialize_cdr(encoded, "reathm_msgs/msg/WinchControllerState")
    assert state.controller == "model_correcting"[:len(frame_id) + 3]
    assert (state.target_force, state.measured_force, state.force_error,
            state.shaft_angle_command, state.spring_stiffness, state.spring_offset,
            state.prediction_horizon) == (10.0, 11.0, 1.0, 0.25, 80.0, 0.125, 0.015)
    assert list(state.model_coefficients) == coefficients
    assert state.safe_mode is True and state.reason == "stale" * (len(frame_id) % 3)

    encoded = wire.encode_allocation_status(
        _header(frame_id), True, False, True, False, 3, 2.5e-5, 0.75,
        ["x", "y", "yaw"][:len(coefficients)], coefficients, coefficients[::-1],
        "slack" if coefficients else "")
    status = STORE.deserialize_cdr(encoded, "reathm_msgs/msg/AllocationStatus")
    assert (status.feasible, status.slack_active, status.converged, status.fallback,
            status.iterations, status.solve_time, status.cost) == (
        True, False, True, False, 3, 2.5e-5, 0.75)
    assert list(status.dof_names) == ["x", "y", "yaw"][:len(coefficients)]
    assert list(status.load_reference) == coefficients
    assert list(status.load_error) == coefficients[::-1]
    assert status.message == ("slack" if coefficients else "")


def test_bad_bytes_are_refused_with_a_reason():
    good = wire.encode_winch_command(_header("winch_1"), 1.0, 2.0, False)
    with pytest.raises(wire.WireError, match="too short"):
        wire.decode_winch_command(good[:-3])
    with pytest.raises(wire.WireError, match="little-endian CDR"):
        wire.decode_winch_command(b"\x00\x00\x00\x00" + good[4:])
    with pytest.raises(wire.WireError, match="little-endian CDR"):
        wire.decode_pose_stamped(b"\x00\x01")
    broken = bytearray(good)
    broken[12] = 200  # frame_id length beyond the buffer
    with pytest.raises(wire.WireError, match="NUL"):
        wire.decode_winch_command(bytes(broken))
    forces = wire.encode_cable_forces(_header(""), ["a", "b"], [1.0, 2.0])
    with pytest.raises(wire.WireError, match="forces"):
        wire.decode_cable_forces(forces[:-8])


def test_header_rounds_to_the_nanosecond_and_carries_over():
    assert wire.header(10.9999999999, "basin").stamp == wire.Stamp(11, 0)
    assert wire.header(-0.5, "").stamp == wire.Stamp(-1, 500000000)


def test_fuzzed_bytes_give_a_message_or_a_wire_error_never_anything_else():
    """Whatever arrives on a loop topic, a decoder returns a message or raises WireError (the
    node reports and drops it): truncations of valid messages at every length, single-byte
    corruptions, random tails after a valid encapsulation header (seeded)."""
    fuzz = np.random.default_rng(20261218)
    head = wire.header(1797619520.5, "winch_1")
    valid = {
        wire.decode_pose_stamped: wire.encode_pose_stamped(head, (1, 2, 3), (0, 0, 0, 1)),
        wire.decode_wrench_stamped: wire.encode_wrench_stamped(head, range(6)),
        wire.decode_cable_forces: wire.encode_cable_forces(head, ["w1", "w2"], [1.0, 2.0]),
        wire.decode_winch_command: wire.encode_winch_command(head, 1.0, 2.0, False),
        wire.decode_winch_state: wire.encode_winch_state(head, 1, 2, 3, 4, False, "OK"),
    }
    for decode, good in valid.items():
        candidates = [good[:length] for length in range(len(good))]
        for _ in range(400):
            corrupt = bytearray(good)
            corrupt[int(fuzz.integers(0, len(good)))] = int(fuzz.integers(0, 256))
            candidates.append(bytes(corrupt))
            candidates.append(wire.ENCAPSULATION + fuzz.bytes(int(fuzz.integers(0, 96))))
        for data in candidates:
            try:
                decode(data)
            except wire.WireError:
                pass
