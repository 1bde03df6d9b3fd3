"""Cable kinematics of a CDPR platform: rotation, cable directions, the structure matrix W(eta)
and its derivatives with respect to the pose.

Frames follow the thesis section 2.2.3: {a} is the basin frame, {b} the platform frame, the pose
eta = (x, y, z, roll, pitch, yaw) with zyx Euler angles (roll-pitch-yaw of REP-103), so that
R(Theta) = R_z(yaw) R_y(pitch) R_x(roll) (eqs. 2.1-2.2, J-2 eqs. (1)-(2)).

A cable leaves the basin at its exit point p_ai and pulls the platform at its anchor
p_ei = p + R r_i^b. The exit point is either fixed (a fuse guides the cable) or it is the point
where the cable leaves the drum tangentially (eq. 2.5), which moves with the platform; describe
the latter with :class:`DrumTangentExits` and pass it wherever exit points are expected.

Every function that takes a pose validates it (shape (6,), finite) and raises
:class:`KinematicsError` (a ``ValueError``) naming the offending argument, including at a pose
where a cable has zero length.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from reathm_common.rotations import (   # R(Theta), eqs. 2.1-2.2 (rotation_matrix re-exported)
    rotation_entries, rotation_matrix,
)

__all__ = [
    "KinematicsError",
    "DrumTangentExits",
    "rotation_matrix",
    "rotation_matrix_derivatives",
    "anchor_positions",
    "tangent_exit_points",
    "tangent_exit_point_jacobians",
    "cable_vectors",
    "structure_matrix",
    "StructureMatrix",
    "structure_matrix_derivatives",
    "structure_matrix_with_derivatives",
]

#: Cables shorter than this (m) have no defined direction.
MINIMUM_CABLE_LENGTH = 1e-9

# Generators of rotations about x, y, z: S_k v = e_k x v (J-2 Appendix A).
_SKEW_X = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_SKEW_Y = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
_SKEW_Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


class KinematicsError(ValueError):
    """Invalid kinematic input: wrong shape, non-finite value, or a degenerate geometry
    (zero cable length, anchor inside a drum)."""


@dataclass(frozen=True)
class DrumTangentExits:
    """Cables that leave their drums tangentially (eq. 2.5, Figure 2.8b), one drum per cable.

    centres: p_ai,0, the drum centres of rotation in {a}, shape (n, 3).
    radii: r, the effective drum radii, shape (n,), >= 0. A radius of 0 is a fixed exit point
        at the centre (a cable guided by a fuse), so fixed and drum exits can be mixed.
    clockwise: winding direction of each drum seen from above (+z), shape (n,) of bool. The
        signs of eq. 2.5b are (+, -) for clockwise and (-, +) for counterclockwise drums.

    The drum axis is vertical (drum and cable in the xy-plane, the assumption of eq. 2.5); the
    exit point keeps the z of the drum centre.
    """

    centres: np.ndarray
    radii: np.ndarray
    clockwise: np.ndarray

    def __post_init__(self) -> None:
        centres = np.array(self.centres, dtype=float)
        if centres.ndim != 2 or centres.shape[1] != 3:
            raise KinematicsError(f"drum centres must have shape (n, 3), got {centres.shape}")
        count = centres.shape[0]
        radii = np.array(np.broadcast_to(np.asarray(self.radii, dtype=float), (count,)))
        clockwise = np.array(np.broadcast_to(np.asarray(self.clockwise, dtype=bool), (count,)))
        if not np.all(np.isfinite(centres)):
            raise KinematicsError("drum centres must be finite")
        if not np.all(np.isfinite(radii)) or np.any(radii < 0.0):
            raise KinematicsError(f"drum radii must be finite and >= 0, got {radii.tolist()}")
        object.__setattr__(self, "centres", centres)
        object.__setattr__(self, "radii", radii)
        object.__setattr__(self, "clockwise", clockwise)

    @property
    def cable_count(self) -> int:
        return self.centres.shape[0]


def _elementary_rotations(roll: float, pitch: float, yaw: float
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rot_x = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    rot_y = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rot_z = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rot_x, rot_y, rot_z


def rotation_matrix_derivatives(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """dR/droll, dR/dpitch, dR/dyaw stacked, shape (3, 3, 3) (J-2 eqs. (A5a)-(A5b), corrected).

    With R = R_z(yaw) R_y(pitch) R_x(roll) and dR_k/dangle = S_k R_k:
    dR/droll = R_z R_y R_x S_x, dR/dpitch = R_z R_y S_y R_x, dR/dyaw = S_z R_z R_y R_x.
    (The printed A5a/A5b swap the angle names and apply the last two to r^a instead of r^b.)
    """
    rot_x, rot_y, rot_z = _elementary_rotations(roll, pitch, yaw)
    rot_zy = rot_z @ rot_y
    return np.stack([
        rot_zy @ rot_x @ _SKEW_X,
        rot_zy @ _SKEW_Y @ rot_x,
        _SKEW_Z @ rot_zy @ rot_x,
    ])


def _check_pose(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (6,):
        raise KinematicsError(
            f"pose must be eta = (x, y, z, roll, pitch, yaw) of shape (6,), "
            f"got shape {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise KinematicsError(f"pose must be finite, got {pose.tolist()}")
    return pose


def _check_points(points: np.ndarray, name: str, count: int | None = None) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise KinematicsError(f"{name} must have shape (n, 3), got {points.shape}")
    if count is not None and points.shape[0] != count:
        raise KinematicsError(
            f"{name} has {points.shape[0]} rows, expected {count} (one per cable)")
    if not np.all(np.isfinite(points)):
        raise KinematicsError(f"{name} must be finite")
    return points


def _check_dofs(dofs: Sequence[int] | None, name: str) -> list[int]:
    if dofs is None:
        return list(range(6))
    selection = [int(dof) for dof in dofs]
    if (not selection or any(dof < 0 or dof > 5 for dof in selection)
            or len(set(selection)) != len(selection)):
        raise KinematicsError(
            f"{name} must be distinct indices into (x, y, z, roll, pitch, yaw), i.e. 0..5, "
            f"got {list(dofs)}")
    return selection


def anchor_positions(pose: np.ndarray, anchors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Anchor positions p_ei = p + R r_i^b and lever arms r_i^a = R r_i^b in {a}, each (n, 3)
    (section 2.2.3, J-2 section 2.1)."""
    pose = _check_pose(pose)
    anchors = _check_points(anchors, "anchors")
    lever_arms = anchors @ rotation_matrix(pose[3], pose[4], pose[5]).T
    return pose[:3] + lever_arms, lever_arms


def _tangent_geometry(anchor_points: np.ndarray, drums: DrumTangentExits):
    """Horizontal offsets and the quantities of eq. 2.5c, with geometry checks."""
    offsets = anchor_points[:, :2] - drums.centres[:, :2]          # (dx, dy): p_ei - p_ai,0
    distance_sq = np.einsum("ij,ij->i", offsets, offsets)           # d^2
    radii = drums.radii
    tangent_sq = distance_sq - radii ** 2                           # l^2
    bad = np.flatnonzero((radii > 0.0) & (tangent_sq <= MINIMUM_CABLE_LENGTH ** 2))
    if bad.size:
        raise KinematicsError(
            f"cable(s) {bad.tolist()}: the anchor is on or inside the drum circle (horizontal "
            f"distance to the drum centre <= drum radius), eq. 2.5 has no tangent point")
    # With r = 0 and the anchor right above the centre, d = 0: the exit point is the centre.
    safe_distance_sq = np.where(distance_sq > 0.0, distance_sq, 1.0)
    tangent = np.sqrt(np.maximum(tangent_sq, 0.0))
    sign = np.where(drums.clockwise, -1.0, 1.0)                     # counterclockwise: (-, +)
    return offsets, safe_distance_sq, tangent, radii, sign


def tangent_exit_points(pose: np.ndarray, anchors: np.ndarray,
                        drums: DrumTangentExits) -> np.ndarray:
    """Effective exit points p_ai of cables leaving their drums tangentially (eq. 2.5), (n, 3).

    p_ai = p_ai,0 + (dx_a, dy_a, 0) with, for d^2 = dx^2 + dy^2 and l = sqrt(d^2 - r^2),
    dx_a = (r^2 dx -/+ dy r l) / d^2 and dy_a = (r^2 dy +/- dx r l) / d^2 (eq. 2.5b), where
    (dx, dy) is the horizontal offset from the drum centre p_ai,0 to the anchor p_ei; signs
    (-, +) for counterclockwise and (+, -) for clockwise drums.
    Raises KinematicsError when an anchor is on or inside its drum circle.
    """
    anchors = _check_points(anchors, "anchors", drums.cable_count)
    anchor_points, _ = anchor_positions(pose, anchors)
    offsets, distance_sq, tangent, radii, sign = _tangent_geometry(anchor_points, drums)
    along = radii ** 2 / distance_sq
    across = sign * radii * tangent / distance_sq
    exits = drums.centres.copy()
    exits[:, 0] += along * offsets[:, 0] - across * offsets[:, 1]
    exits[:, 1] += along * offsets[:, 1] + across * offsets[:, 0]
    return exits


def tangent_exit_point_jacobians(pose: np.ndarray, anchors: np.ndarray, drums: DrumTangentExits
                                 ) -> np.ndarray:
    """d p_ai / d p_ei of eq. 2.5, shape (n, 3, 3): how the tangent exit point moves when the
    anchor moves (only the horizontal 2x2 block is non-zero).

    Differentiating eq. 2.5b with D = (dx, dy), J = [[0, -1], [1, 0]], s = -1 (clockwise) or +1:
    d(p_a)/dD = (r^2/d^2) (I - 2 D D^T / d^2) + s r [ (l/d^2) J + J D D^T (1/(l d^2) - 2 l/d^4) ].
    """
    anchors = _check_points(anchors, "anchors", drums.cable_count)
    anchor_points, _ = anchor_positions(pose, anchors)
    offsets, distance_sq, tangent, radii, sign = _tangent_geometry(anchor_points, drums)
    count = anchors.shape[0]
    rotate = np.array([[0.0, -1.0], [1.0, 0.0]])
    outer = offsets[:, :, None] * offsets[:, None, :]                              # D D^T
    eye = np.eye(2)
    safe_tangent = np.where(tangent > 0.0, tangent, 1.0)
    along = ((radii ** 2 / distance_sq)[:, None, None]
             * (eye - 2.0 * outer / distance_sq[:, None, None]))
    across_scale = sign * radii
    across = across_scale[:, None, None] * (
        (tangent / distance_sq)[:, None, None] * rotate
        + (rotate @ outer) * (1.0 / (safe_tangent * distance_sq)
                              - 2.0 * tangent / distance_sq ** 2)[:, None, None])
    jacobians = np.zeros((count, 3, 3))
    jacobians[:, :2, :2] = np.where((radii > 0.0)[:, None, None], along + across, 0.0)
    return jacobians


def _resolve_exits(pose: np.ndarray, exit_points, anchors: np.ndarray):
    """Exit points for this pose and, for drums, the exit-point jacobians (None when fixed)."""
    if isinstance(exit_points, DrumTangentExits):
        return (tangent_exit_points(pose, anchors, exit_points),
                tangent_exit_point_jacobians(pose, anchors, exit_points))
    return _check_points(exit_points, "exit_points", anchors.shape[0]), None


def cable_vectors(pose: np.ndarray, exit_points, anchors: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit cable directions u_i, cable lengths |p_ai - p_ei| and lever arms r_i^a (eq. 2.4).

    pose: eta, shape (6,); exit_points: p_a, shape (n, 3) in {a}, or a DrumTangentExits (the
    exit points of eq. 2.5 are then computed for this pose); anchors: r^b, shape (n, 3).
    Returns (unit_vectors (n, 3), lengths (n,), lever_arms (n, 3)), with
    p_ei = p + R r_i^b and u_i = (p_ai - p_ei) / |p_ai - p_ei|.
    Raises KinematicsError (a ValueError) when a cable has zero length (its direction is
    undefined) or an input has the wrong shape or is not finite.
    """
    pose = _check_pose(pose)
    anchors = _check_points(anchors, "anchors")
    exits, _ = _resolve_exits(pose, exit_points, anchors)
    return _cable_vectors(pose, exits, anchors)


def _cable_vectors(pose: np.ndarray, exits: np.ndarray, anchors: np.ndarray):
    lever_arms = anchors @ rotation_matrix(pose[3], pose[4], pose[5]).T
    spans = exits - (pose[:3] + lever_arms)
    lengths = np.sqrt(np.einsum("ij,ij->i", spans, spans))
    if np.any(lengths < MINIMUM_CABLE_LENGTH):
        zero = [int(i) for i in np.flatnonzero(lengths < MINIMUM_CABLE_LENGTH)]
        raise KinematicsError(f"cable(s) {zero} have zero length at pose {pose.tolist()}")
    return spans / lengths[:, None], lengths, lever_arms


def structure_matrix(pose: np.ndarray, exit_points, anchors: np.ndarray,
                     controlled_dofs: Sequence[int] | None = None) -> np.ndarray:
    """W(eta) of eq. 2.4 (J-2 eq. (3)): column i is q_i = [u_i; r_i^a x u_i], rows limited to
    the controlled DOFs (indices into x, y, z, roll, pitch, yaw), so that w = W f with w in {a},
    moments about O^b. exit_points: (n, 3) fixed p_a, or a DrumTangentExits (eq. 2.5).
    Returns shape (m, n), m = len(controlled_dofs) (6 when None)."""
    rows = _check_dofs(controlled_dofs, "controlled_dofs")
    unit_vectors, _, lever_arms = cable_vectors(pose, exit_points, anchors)
    full = np.vstack([unit_vectors.T, np.cross(lever_arms, unit_vectors).T])
    if controlled_dofs is None:
        return full
    return full[rows, :]


class StructureMatrix:
    """W(eta) of eq. 2.4 for one rig, evaluated pose after pose: :func:`structure_matrix`
    with the rig's geometry checked once and, for fixed exit points, the per-pose work in
    plain floats (for n = 4 the array version spends most of its time in the overhead of a
    dozen numpy calls on 3-vectors). The roll and pitch moments are computed only when those
    rows are controlled, and the controlled rows are gathered straight into one C-ordered
    (m, n) array. Drum exits (eq. 2.5) take :func:`structure_matrix` itself. Same results as
    :func:`structure_matrix` to rounding."""

    def __init__(self, exit_points, anchors: np.ndarray,
                 controlled_dofs: Sequence[int] | None = None):
        self._anchors = _check_points(anchors, "anchors")
        self._rows = _check_dofs(controlled_dofs, "controlled_dofs")
        self._controlled_dofs = None if controlled_dofs is None else list(self._rows)
        self._drums = exit_points if isinstance(exit_points, DrumTangentExits) else None
        if self._drums is None:
            exits = _check_points(exit_points, "exit_points", self._anchors.shape[0])
            self._cables = [(tuple(exit.tolist()), tuple(anchor.tolist()))
                            for exit, anchor in zip(exits, self._anchors)]
            count = len(self._cables)
            self._shape = (len(self._rows), count)
            # Positions of W's entries, row by row, in the list of the six components of
            # q_1, ..., q_n (column i's component j at 6 i + j).
            self._entries = [6 * cable + row for row in self._rows for cable in range(count)]
            # Roll and pitch moments (rows 3, 4) are computed only when controlled.
            self._tilt_moments = any(row in (3, 4) for row in self._rows)

    def __call__(self, pose: Sequence[float]) -> np.ndarray:
        """W(eta), shape (m, n); KinematicsError for a pose that is not 6 finite numbers or
        at which a cable has zero length."""
        if self._drums is not None:
            return structure_matrix(pose, self._drums, self._anchors, self._controlled_dofs)
        if type(pose) is not np.ndarray or pose.dtype != np.float64 or pose.shape != (6,):
            pose = _check_pose(pose)
        values = pose.tolist()
        if not all(map(math.isfinite, values)):
            _check_pose(pose)                         # raises, naming the pose
        x, y, z, roll, pitch, yaw = values
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_entries(roll, pitch, yaw)
        tilt_moments = self._tilt_moments
        components = []                               # q_1, then q_2, ..., 6 entries each
        for index, ((ax, ay, az), (bx, by, bz)) in enumerate(self._cables):
            # r_i^a = R r_i^b, u_i = (p_ai - p - r_i^a) / |...|, q_i = [u_i; r_i^a x u_i]
            lx = r00 * bx + r01 * by + r02 * bz
            ly = r10 * bx + r11 * by + r12 * bz
            lz = r20 * bx + r21 * by + r22 * bz
            sx, sy, sz = ax - (x + lx), ay - (y + ly), az - (z + lz)
            length = math.sqrt(sx * sx + sy * sy + sz * sz)
            if length < MINIMUM_CABLE_LENGTH:
                raise KinematicsError(f"cable(s) [{index}] have zero length at pose {values}")
            ux, uy, uz = sx / length, sy / length, sz / length
            if tilt_moments:
                components += (ux, uy, uz, ly * uz - lz * uy, lz * ux - lx * uz,
                               lx * uy - ly * ux)
            else:
                components += (ux, uy, uz, 0.0, 0.0, lx * uy - ly * ux)
        return np.array([components[entry] for entry in self._entries]).reshape(self._shape)


def structure_matrix_with_derivatives(pose: np.ndarray, exit_points, anchors: np.ndarray,
                                      controlled_dofs: Sequence[int] | None = None,
                                      pose_dofs: Sequence[int] | None = None
                                      ) -> tuple[np.ndarray, np.ndarray]:
    """W(eta) (eq. 2.4) and its pose derivatives dW/deta_k (J-2 eqs. (A4)-(A5)) at once.

    Returns (W of shape (m, n), dW of shape (k, m, n)) where dW[j] = dW/d eta[pose_dofs[j]],
    m = len(controlled_dofs) and k = len(pose_dofs). pose_dofs defaults to controlled_dofs
    (J-2 differentiates with respect to the controlled DOFs eta_3 = (x, y, yaw)), and to all
    six DOFs when controlled_dofs is None too.

    Column derivative (A4): d q_i = [d u_i; r_i^a x d u_i + d r_i^a x u_i], with
    d r_i^a = (dR/d angle) r_i^b for rotations (A5a-b, corrected), 0 for translations, and
    d u_i = (I - u_i u_i^T) / l_i * d(p_ai - p_ei)   (A5c-h; the printed A5c has l^2 for l^3).
    For fixed exit points d(p_ai - p_ei) = -d p_ei; for drum exits (eq. 2.5) the exit point
    moves too: d(p_ai - p_ei) = (dp_ai/dp_ei - I) d p_ei.
    """
    rows = _check_dofs(controlled_dofs, "controlled_dofs")
    columns = _check_dofs(pose_dofs if pose_dofs is not None else controlled_dofs, "pose_dofs")
    pose = _check_pose(pose)
    anchors = _check_points(anchors, "anchors")
    exits, exit_jacobians = _resolve_exits(pose, exit_points, anchors)
    unit_vectors, lengths, lever_arms = _cable_vectors(pose, exits, anchors)
    count = anchors.shape[0]

    # d p_ei / d eta_k and d r_i^a / d eta_k for the six pose DOFs, shape (6, n, 3).
    lever_derivatives = np.zeros((6, count, 3))
    lever_derivatives[3:] = np.einsum("kab,nb->kna", rotation_matrix_derivatives(*pose[3:]),
                                      anchors)
    anchor_derivatives = lever_derivatives.copy()
    anchor_derivatives[0, :, 0] = 1.0
    anchor_derivatives[1, :, 1] = 1.0
    anchor_derivatives[2, :, 2] = 1.0
    anchor_derivatives = anchor_derivatives[columns]
    lever_derivatives = lever_derivatives[columns]

    if exit_jacobians is None:
        span_derivatives = -anchor_derivatives
    else:
        span_derivatives = (np.einsum("nab,knb->kna", exit_jacobians, anchor_derivatives)
                            - anchor_derivatives)
    along = np.einsum("kna,na->kn", span_derivatives, unit_vectors)
    unit_derivatives = (span_derivatives - along[:, :, None] * unit_vectors) / lengths[:, None]
    moment_derivatives = (np.cross(lever_arms, unit_derivatives)
                          + np.cross(lever_derivatives, unit_vectors))
    full_derivatives = np.concatenate([unit_derivatives, moment_derivatives], axis=2)  # (k, n, 6)
    full = np.vstack([unit_vectors.T, np.cross(lever_arms, unit_vectors).T])
    return full[rows, :], np.ascontiguousarray(full_derivatives.transpose(0, 2, 1)[:, rows, :])


def structure_matrix_derivatives(pose: np.ndarray, exit_points, anchors: np.ndarray,
                                 controlled_dofs: Sequence[int] | None = None,
                                 pose_dofs: Sequence[int] | None = None) -> np.ndarray:
    """dW/deta_k of J-2 eqs. (A4)-(A5), shape (k, m, n); see structure_matrix_with_derivatives."""
    return structure_matrix_with_derivatives(pose, exit_points, anchors, controlled_dofs,
                                             pose_dofs)[1]
