"""Benchmark: the loop's messages through reathm_common.wire against rclpy's own conversion, in
the same run.

Per message type: rclpy ``deserialize_message`` (what a typed subscription does with each
message) against ``wire.decode_*`` (a raw subscription), and building the rclpy message plus
``serialize_message`` (a typed publish) against ``wire.encode_*`` (a raw publish). Median
microseconds per call over ``--calls`` calls, best of five rounds. Run from the repository root:

    .venv/bin/python bench/wire.py [--calls 20000]
"""
from __future__ import annotations

import argparse
import json
import sys
import timeit

from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from reathm_msgs.msg import CableForces, WinchCommand, WinchControllerState, WinchState

from reathm_common import wire

HEADER = wire.Header(wire.Stamp(1797619520, 5_000_000), "winch_1")


def _typed_pose():
    message = PoseStamped()
    message.header.stamp.sec, message.header.frame_id = 1797619520, "basin"
    (message.pose.position.x, message.pose.position.y, message.pose.position.z) = 0.1, 0.2, 0.3
    message.pose.orientation.w = 1.0
    return message


def _typed_wrench():
    message = WrenchStamped()
    message.header.frame_id = "basin"
    message.wrench.force.x, message.wrench.torque.z = 1.0, 2.0
    return message


def _typed_forces():
    return CableForces(cable_names=["winch_1", "winch_2", "winch_3", "winch_4"],
                       forces=[10.0, 11.0, 12.0, 13.0])


def _typed_command():
    message = WinchCommand(shaft_angle=1.0, target_force=10.0, safe_mode=False)
    message.header.frame_id = "winch_1"
    return message


def _typed_state():
    message = WinchState(shaft_angle=1.0, drum_angle=2.0, drum_velocity=0.1, force=10.0,
                         fault=False, drive_state="SIMULATED")
    message.header.frame_id = "winch_1"
    return message


def _typed_controller():
    return WinchControllerState(controller="predictive", target_force=10.0, measured_force=10.1,
                                force_error=0.1, shaft_angle_command=1.0, spring_stiffness=80.0,
                                spring_offset=0.1, prediction_horizon=0.015,
                                model_coefficients=[0.0, 0.0, 0.0, 0.0], reason="")


CASES = {
    "PoseStamped": (PoseStamped, _typed_pose, wire.decode_pose_stamped,
                    lambda: wire.encode_pose_stamped(HEADER, (0.1, 0.2, 0.3),
                                                     (0.0, 0.0, 0.0, 1.0))),
    "WrenchStamped": (WrenchStamped, _typed_wrench, wire.decode_wrench_stamped,
                      lambda: wire.encode_wrench_stamped(HEADER, (1.0, 0, 0, 0, 0, 2.0))),
    "CableForces": (CableForces, _typed_forces, wire.decode_cable_forces,
                    lambda: wire.encode_cable_forces(
                        HEADER, ("winch_1", "winch_2", "winch_3", "winch_4"),
                        (10.0, 11.0, 12.0, 13.0))),
    "WinchCommand": (WinchCommand, _typed_command, wire.decode_winch_command,
                     lambda: wire.encode_winch_command(HEADER, 1.0, 10.0, False)),
    "WinchState": (WinchState, _typed_state, wire.decode_winch_state,
                   lambda: wire.encode_winch_state(HEADER, 1.0, 2.0, 0.1, 10.0, False,
                                                   "SIMULATED")),
    "WinchControllerState": (WinchControllerState, _typed_controller, None,
                             lambda: wire.encode_winch_controller_state(
                                 HEADER, "predictive", 10.0, 10.1, 0.1, 1.0, 80.0, 0.1, 0.015,
                                 (0.0, 0.0, 0.0, 0.0), False, "")),
}


def _us(function, calls: int) -> float:
    return min(timeit.repeat(function, number=calls, repeat=5)) / calls * 1e6


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000)
    calls = parser.parse_args().calls
    results = {}
    print(f"{'us per message':22s} {'rclpy decode':>13s} {'wire decode':>12s} "
          f"{'rclpy build+encode':>19s} {'wire encode':>12s}")
    for name, (message_type, typed, decode, encode) in CASES.items():
        data = serialize_message(typed())
        row = {"rclpy_decode_us": _us(lambda: deserialize_message(data, message_type), calls),
               "wire_decode_us": _us(lambda: decode(data), calls) if decode else None,
               "rclpy_encode_us": _us(lambda: serialize_message(typed()), calls),
               "wire_encode_us": _us(encode, calls)}
        results[name] = row
        wire_decode = f"{row['wire_decode_us']:12.1f}" if decode else f"{'-':>12s}"
        print(f"{name:22s} {row['rclpy_decode_us']:13.1f} {wire_decode} "
              f"{row['rclpy_encode_us']:19.1f} {row['wire_encode_us']:12.1f}")
    print(json.dumps({"benchmark": "wire", "calls": calls, "results": results}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
