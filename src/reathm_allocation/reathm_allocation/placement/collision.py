"""Cable collision, J-2 section 2.4, Algorithm 1: at every pose of the grid, the shortest
distance from each cable to every other line segment (the other cables and the edges of the
convex platform hull); a distance below the critical distance delta_lim is a collision.

Cables are the straight segments from the anchor p_ei = p + R r_i^b to the exit point p_ai.
The n(n-1)/2 cable pairs are checked directly. Each cable starts on the hull (its anchor is a
vertex or on an edge of the hull polygon, spec.PlatformHull), so the hull edges through its own
anchor are not distance-checked; instead the cable must leave the hull outwards there: it
collides (distance 0) when its direction, seen in {b} in the hull plane, points into the
polygon (strictly inside every incident edge's half-plane). The remaining edges are
distance-checked like the cables.

Segment-to-segment distance: the closest points of two segments, minimising over the segment
parameters with clamping to [0, 1] (the classic closed form, e.g. Ericson, Real-Time Collision
Detection, 5.1.9), vectorised over any leading dimensions.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reathm_allocation.kinematics import rotation_matrix
from reathm_allocation.placement.spec import PlacementProblem

__all__ = ["segment_distances", "CollisionCheck", "check_collisions"]

_PARALLEL = 1e-12


def segment_distances(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray,
                      q1: np.ndarray) -> np.ndarray:
    """Shortest distances between segments [p0, p1] and [q0, q1], arrays (..., 3) broadcast
    against each other; returns (...). Degenerate (point) segments are handled."""
    d1 = np.asarray(p1, dtype=float) - p0
    d2 = np.asarray(q1, dtype=float) - q0
    r = np.asarray(p0, dtype=float) - q0
    d1, d2, r = np.broadcast_arrays(d1, d2, r)
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    b = np.einsum("...i,...i->...", d1, d2)
    c = np.einsum("...i,...i->...", d1, r)
    f = np.einsum("...i,...i->...", d2, r)
    safe_a = np.where(a > _PARALLEL, a, 1.0)
    safe_e = np.where(e > _PARALLEL, e, 1.0)
    denominator = a * e - b * b
    # s on the first segment: from the infinite-line solution (0 for parallel lines), clamped.
    s = np.where(denominator > _PARALLEL * np.maximum(a * e, 1e-300),
                 np.clip((b * f - c * e) / np.where(denominator > 0.0, denominator, 1.0),
                         0.0, 1.0),
                 0.0)
    t = (b * s + f) / safe_e
    # t outside [0, 1]: clamp it and recompute s for that end of the second segment.
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0),
                 np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # Point segments.
    s = np.where(a > _PARALLEL, s, 0.0)
    t = np.where(e > _PARALLEL, t, 0.0)
    both_points = (a <= _PARALLEL) & (e <= _PARALLEL)
    s = np.where((a > _PARALLEL) & (e <= _PARALLEL), np.clip(-c / safe_a, 0.0, 1.0), s)
    t = np.where((a <= _PARALLEL) & (e > _PARALLEL), np.clip(f / safe_e, 0.0, 1.0), t)
    gap = r + d1 * s[..., None] - d2 * t[..., None]
    distance = np.sqrt(np.einsum("...i,...i->...", gap, gap))
    return np.where(both_points, np.sqrt(np.einsum("...i,...i->...", r, r)), distance)


@dataclass(frozen=True)
class CollisionCheck:
    """Algorithm 1 over a set of poses.

    cable_distances: (P, n, n) distances between cables (diagonal +inf).
    hull_distances: (P, n) distance of each cable to the hull edges other than its own (0 where
        it enters the hull at its anchor).
    critical_distance: delta_lim.
    """

    poses: np.ndarray
    cable_distances: np.ndarray
    hull_distances: np.ndarray
    critical_distance: float

    @property
    def clearance(self) -> np.ndarray:
        """The smallest distance at each pose (P,)."""
        return np.minimum(self.cable_distances.min(axis=(1, 2)), self.hull_distances.min(axis=1))

    @property
    def collides(self) -> np.ndarray:
        return self.clearance < self.critical_distance

    def describe(self, index: int) -> str:
        """Which segments are closest at pose ``index``, e.g. 'cables 1 and 2 (3.1 mm)'."""
        cables = self.cable_distances[index]
        hull = self.hull_distances[index]
        i, j = np.unravel_index(np.argmin(cables), cables.shape)
        k = int(np.argmin(hull))
        if cables[i, j] <= hull[k]:
            return f"cables {min(i, j) + 1} and {max(i, j) + 1} ({1000 * cables[i, j]:.1f} mm)"
        if hull[k] == 0.0:
            return f"cable {k + 1} and the platform hull (it leaves its anchor into the hull)"
        return f"cable {k + 1} and the platform hull ({1000 * hull[k]:.1f} mm)"


def check_collisions(problem: PlacementProblem, exit_points: np.ndarray,
                     poses: np.ndarray) -> CollisionCheck:
    """Algorithm 1 at each (x, y, yaw) pose for the given exit points (n, 3)."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    exit_points = np.asarray(exit_points, dtype=float)
    hull = problem.hull
    anchors_b = problem.anchors
    rotations = np.array([rotation_matrix(0.0, 0.0, yaw) for yaw in poses[:, 2]])  # (P, 3, 3)
    translations = np.column_stack([poses[:, :2], np.zeros(len(poses))])           # (P, 3)
    anchors = (translations[:, None, :]
               + np.einsum("pab,nb->pna", rotations, anchors_b))                   # (P, n, 3)
    exits = np.broadcast_to(exit_points, anchors.shape)
    count = anchors_b.shape[0]

    cable_distances = segment_distances(anchors[:, :, None, :], exits[:, :, None, :],
                                        anchors[:, None, :, :], exits[:, None, :, :])
    cable_distances[:, np.arange(count), np.arange(count)] = np.inf

    corners = (translations[:, None, :]
               + np.einsum("pab,kb->pka", rotations, hull.vertices))               # (P, k, 3)
    next_corners = np.roll(corners, -1, axis=1)
    edge_distances = segment_distances(anchors[:, :, None, :], exits[:, :, None, :],
                                       corners[:, None, :, :],
                                       next_corners[:, None, :, :])                # (P, n, k)
    # R^T (p_a - p_e)
    directions_b = np.einsum("pba,pnb->pna", rotations, exits - anchors)[:, :, :2]
    normals = hull.inward_normals()
    hull_distances = np.empty((len(poses), count))
    for cable, own_edges in enumerate(hull.anchor_edges):
        others = [edge for edge in range(hull.edge_count) if edge not in own_edges]
        distance = (edge_distances[:, cable, others].min(axis=1) if others
                    else np.full(len(poses), np.inf))
        inward = np.all(directions_b[:, cable, :] @ normals[list(own_edges)].T > 1e-12, axis=1)
        hull_distances[:, cable] = np.where(inward, 0.0, distance)
    return CollisionCheck(poses, cable_distances, hull_distances, hull.critical_distance)
