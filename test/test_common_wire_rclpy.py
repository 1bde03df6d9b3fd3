"""reathm_common.wire against rclpy's own typesupport (what rmw_fastrtps puts on the wire):
rclpy deserializes every encoded message to the same fields, and the decoders read rclpy's
serialization back, for every alignment case of the frame id."""
from __future__ import annotations

from conftest import require_ros

require_ros()

import pytest  # noqa: E402
from geometry_msgs.msg import PoseStamped, WrenchStamped  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from reathm_msgs.msg import (  # noqa: E402
    AllocationStatus, CableForces, WinchCommand, WinchControllerState, WinchState,
)

from reathm_common import wire  # noqa: E402

FRAMES = ["", "a", "abc", "basin", "winch_1", "winch_12", "frame_of_fifteen"]


def _stamped(message, frame_id):
    message.header.stamp.sec, message.header.stamp.nanosec = 1797619520, 987654321
    message.header.frame_id = frame_id
    return message


@pytest.mark.parametrize("frame_id", FRAMES)
def test_rclpy_reads_what_the_encoders_write(frame_id):
    header = wire.Header(wire.Stamp(1797619520, 987654321), frame_id)
    pose = deserialize_message(wire.encode_pose_stamped(header, (1.0, 2.0, 3.0),
                                                        (0.1, 0.2, 0.3, 0.9)), PoseStamped)
    assert pose.header == _stamped(PoseStamped(), frame_id).header
    assert (pose.pose.position.x, pose.pose.orientation.w) == (1.0, 0.9)
    wrench = deserialize_message(wire.encode_wrench_stamped(header, range(1, 7)), WrenchStamped)
    assert (wrench.wrench.force.x, wrench.wrench.torque.z) == (1.0, 6.0)
    forces = deserialize_message(wire.encode_cable_forces(header, ["w1", "w22"], [1.5, 2.5]),
                                 CableForces)
    assert list(forces.cable_names) == ["w1", "w22"] and list(forces.forces) == [1.5, 2.5]
    command = deserialize_message(wire.encode_winch_command(header, 0.5, 7.0, True),
                                  WinchCommand)
    assert command == _stamped(WinchCommand(shaft_angle=0.5, target_force=7.0, safe_mode=True),
                               frame_id)
    state = deserialize_message(wire.encode_winch_state(header, 1.0, 2.0, 3.0, 4.0, False,
                                                        "SIMULATED"), WinchState)
    assert state == _stamped(WinchState(shaft_angle=1.0, drum_angle=2.0, drum_velocity=3.0,
                                        force=4.0, drive_state="SIMULATED"), frame_id)
    for coefficients in ([], [1.0, 2.0, 3.0, 4.0]):
        controller = deserialize_message(wire.encode_winch_controller_state(
            header, "predictive", 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, coefficients, True,
            "stale"), WinchControllerState)
        assert controller == _stamped(WinchControllerState(
            controller="predictive", target_force=1.0, measured_force=2.0, force_error=3.0,
            shaft_angle_command=4.0, spring_stiffness=5.0, spring_offset=6.0,
            prediction_horizon=7.0, model_coefficients=coefficients, safe_mode=True,
            reason="stale"), frame_id)
        status = deserialize_message(wire.encode_allocation_status(
            header, True, True, False, True, 4, 1e-4, 2.0, ["x", "yaw"][:len(coefficients)],
            coefficients, coefficients, "m"), AllocationStatus)
        assert status == _stamped(AllocationStatus(
            feasible=True, slack_active=True, converged=False, fallback=True, iterations=4,
            solve_time=1e-4, cost=2.0, dof_names=["x", "yaw"][:len(coefficients)],
            load_reference=coefficients, load_error=coefficients, message="m"), frame_id)


@pytest.mark.parametrize("frame_id", FRAMES)
def test_the_decoders_read_what_rclpy_writes(frame_id):
    pose = _stamped(PoseStamped(), frame_id)
    pose.pose.position.x, pose.pose.orientation.w = -4.0, 1.0
    decoded = wire.decode_pose_stamped(serialize_message(pose))
    assert decoded.header == wire.Header(wire.Stamp(1797619520, 987654321), frame_id)
    assert decoded.pose.position.x == -4.0 and decoded.pose.orientation.w == 1.0
    wrench = _stamped(WrenchStamped(), frame_id)
    wrench.wrench.torque.y = 3.25
    assert wire.decode_wrench_stamped(serialize_message(wrench)).wrench.torque.y == 3.25
    forces = _stamped(CableForces(cable_names=["a", "bb", "ccc"], forces=[1.0, 2.0, 3.0]),
                      frame_id)
    decoded_forces = wire.decode_cable_forces(serialize_message(forces))
    assert decoded_forces.cable_names == ("a", "bb", "ccc")
    assert decoded_forces.forces == (1.0, 2.0, 3.0)
    command = _stamped(WinchCommand(shaft_angle=2.0, target_force=3.0, safe_mode=True), frame_id)
    assert wire.decode_winch_command(serialize_message(command))[1:] == (2.0, 3.0, True)
    state = _stamped(WinchState(shaft_angle=1.0, drum_angle=2.0, drum_velocity=3.0, force=4.0,
                                fault=True, drive_state="FAULT"), frame_id)
    assert wire.decode_winch_state(serialize_message(state))[1:] == (1.0, 2.0, 3.0, 4.0, True,
                                                                      "FAULT")
