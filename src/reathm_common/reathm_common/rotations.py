"""The thesis's zyx Euler angles as a rotation matrix and as unit quaternions (ROS-free: the
kinematics, the motion-capture client, the nodes' messages and the in-process bag writer
share them)."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["rotation_matrix", "quaternion_from_euler", "euler_from_quaternion"]


def rotation_entries(roll: float, pitch: float, yaw: float) -> tuple[float, ...]:
    """The nine entries of R(Theta) = R_z(yaw) R_y(pitch) R_x(roll), row by row, as floats
    (thesis eqs. 2.1-2.2): for a hot path that would only unpack the array."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,
            sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,
            -sp, cp * sr, cp * cr)


def rotation_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R(Theta) = R_z(yaw) R_y(pitch) R_x(roll), mapping {b} to {a} (thesis eqs. 2.1-2.2)."""
    return np.array(rotation_entries(roll, pitch, yaw)).reshape(3, 3)


def quaternion_from_euler(roll: float, pitch: float,
                          yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of R = R_z(yaw) R_y(pitch) R_x(roll) (thesis eq. 2.1, REP-103
    roll-pitch-yaw)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def euler_from_quaternion(x: float, y: float, z: float, w: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw), the zyx Euler angles of the thesis, of a unit quaternion."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw
