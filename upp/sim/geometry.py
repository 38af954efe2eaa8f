"""Planar geometry: yaw quaternions, angle wrapping, cuboid footprints and their overlap, and the
oriented boxes (:class:`Box`) the scripted experts plan with.

Everything planar is a pure function of poses ``(x_m, y_m, theta_rad)``; box half extents are
``(half_length_m, half_width_m)`` along the box's own x and y axes; a cuboid's yaw is symmetric
modulo pi (:func:`yaw_diff_mod_pi`, :func:`angle_diff_mod_pi`).

Quaternions are ``[w, x, y, z]`` (w first), as in MuJoCo and docs/conventions.md (Frames).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

QUAT_NORM_TOL = 1e-6
"""Quaternions shorter than this cannot be normalized and are rejected."""


def wrap_angle(angle_rad: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle to (-pi, pi]."""
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle_rad, dtype=np.float64), 2.0 * np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def yaw_diff_mod_pi(a_rad: float | np.ndarray, b_rad: float | np.ndarray) -> float | np.ndarray:
    """Absolute yaw difference of two cuboids, which are symmetric under a half turn: in [0, pi/2]."""
    d = np.mod(np.asarray(a_rad, dtype=np.float64) - np.asarray(b_rad, dtype=np.float64), np.pi)
    d = np.minimum(d, np.pi - d)
    return float(d) if np.ndim(d) == 0 else d


def yaw_quat(yaw_rad: float) -> np.ndarray:
    """Unit quaternion (4,) of a rotation by ``yaw_rad`` about the world z axis."""
    return np.array([math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)])


def normalize_quat(quat: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) from ``quat``; raises on a non-finite or (near) zero quaternion."""
    q = np.asarray(quat, dtype=np.float64)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise ValueError(f"quaternion must be 4 finite numbers [w, x, y, z], got {quat!r}")
    n = float(np.linalg.norm(q))
    if n < QUAT_NORM_TOL:
        raise ValueError(f"quaternion must have a non-zero norm, got {quat!r}")
    return q / n


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion [w, x, y, z]."""
    w, x, y, z = np.asarray(quat, dtype=np.float64)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] (w >= 0) of a rotation matrix (3, 3)."""
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=np.float64).reshape(9))
    return q if q[0] >= 0 else -q


def heading_of_axis(mat: np.ndarray, axis: int = 0) -> float:
    """Yaw (rad) of a body's local ``axis`` projected on the table plane: its planar heading.

    For a tool pointing down this is the yaw of the closest yaw-only rotation; for a cuboid with
    its long axis as local x it is the object's ``theta``. Undefined (an error) when the axis is
    vertical.
    """
    v = np.asarray(mat, dtype=np.float64)[:, axis]
    if math.hypot(v[0], v[1]) < 1e-9:
        raise ValueError(f"axis {axis} is vertical; its heading is undefined")
    return math.atan2(v[1], v[0])


def rect_corners(x_m: float, y_m: float, theta_rad: float, length_m: float, width_m: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle centred at (x, y), long side ``length_m`` along heading theta."""
    c, s = math.cos(theta_rad), math.sin(theta_rad)
    hl, hw = length_m / 2.0, width_m / 2.0
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + np.array([x_m, y_m])


def _axes(corners: np.ndarray) -> np.ndarray:
    edges = np.roll(corners, -1, axis=0) - corners
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def polygon_separation(a: np.ndarray, b: np.ndarray) -> float:
    """Largest separating-axis gap (m) between convex polygons ``a`` (n, 2) and ``b`` (m, 2).

    Positive: the polygons are apart by at least this much along some edge normal (for
    rectangles it is the exact gap when they are separated along an edge normal and a lower
    bound otherwise); zero or negative: they touch or overlap (minus the penetration depth).
    """
    best = -math.inf
    for axis in np.concatenate([_axes(a), _axes(b)]):
        pa, pb = a @ axis, b @ axis
        gap = max(pb.min() - pa.max(), pa.min() - pb.max())
        best = max(best, gap)
    return float(best)


def polygon_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance (m) between convex polygons ``a`` and ``b``; 0 when they overlap."""
    if polygon_separation(a, b) <= 0.0:
        return 0.0
    return min(_point_polygon_edges_distance(a, b), _point_polygon_edges_distance(b, a))


def _point_polygon_edges_distance(points: np.ndarray, poly: np.ndarray) -> float:
    starts = poly
    edges = np.roll(poly, -1, axis=0) - poly  # (m, 2)
    rel = points[:, None, :] - starts[None, :, :]  # (n, m, 2)
    t = np.clip((rel * edges).sum(-1) / (edges * edges).sum(-1), 0.0, 1.0)  # (n, m)
    closest = starts[None] + t[..., None] * edges[None]
    return float(np.linalg.norm(points[:, None, :] - closest, axis=-1).min())


# ----------------------------------------------------------------------------- oriented boxes
def angle_diff_mod_pi(a_rad: float, b_rad: float) -> float:
    """Signed smallest rotation taking yaw ``b`` onto yaw ``a`` for a pi-symmetric body, in [-pi/2, pi/2)."""
    return float((a_rad - b_rad + np.pi / 2.0) % np.pi - np.pi / 2.0)


def rot2(angle_rad: float) -> np.ndarray:
    """2-D rotation matrix, shape (2, 2)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s], [s, c]])


def unit(v: np.ndarray) -> np.ndarray:
    """``v`` normalised; a zero vector is an error, not a NaN."""
    v = np.asarray(v, dtype=np.float64)
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise ValueError(f"cannot normalise a zero vector {v.tolist()}")
    return v / n


def perp(v: np.ndarray) -> np.ndarray:
    """``v`` rotated by +90 degrees (counter-clockwise)."""
    return np.array([-v[1], v[0]])


def cross2(a: np.ndarray, b: np.ndarray) -> float:
    """z component of the 3-D cross product of two planar vectors."""
    return float(a[0] * b[1] - a[1] * b[0])


@dataclass(frozen=True)
class Box:
    """An oriented rectangle on the table: centre ``(x, y)``, yaw ``theta`` about +z, and half extents
    along its own x axis (``half_length_m``) and y axis (``half_width_m``)."""

    x: float
    y: float
    theta: float
    half_length_m: float
    half_width_m: float

    def __post_init__(self) -> None:
        vals = (self.x, self.y, self.theta, self.half_length_m, self.half_width_m)
        if not all(np.isfinite(vals)):
            raise ValueError(f"Box fields must be finite, got {vals}")
        if self.half_length_m <= 0 or self.half_width_m <= 0:
            raise ValueError(
                f"Box half extents must be positive, got ({self.half_length_m}, {self.half_width_m})"
            )

    @property
    def center(self) -> np.ndarray:
        return np.array([self.x, self.y])

    @property
    def half_extents(self) -> np.ndarray:
        return np.array([self.half_length_m, self.half_width_m])

    @property
    def axes(self) -> np.ndarray:
        """Rows: the box's x axis (long) and y axis (short) in the world frame, shape (2, 2)."""
        c, s = np.cos(self.theta), np.sin(self.theta)
        return np.array([[c, s], [-s, c]])

    def to_local(self, points_w: np.ndarray) -> np.ndarray:
        """World points (..., 2) expressed in the box frame (..., 2)."""
        return (np.asarray(points_w, dtype=np.float64) - self.center) @ self.axes.T

    def to_world(self, points_l: np.ndarray) -> np.ndarray:
        """Box-frame points (..., 2) expressed in the world frame (..., 2)."""
        return np.asarray(points_l, dtype=np.float64) @ self.axes + self.center

    def corners(self) -> np.ndarray:
        """The four corners, counter-clockwise, shape (4, 2)."""
        hl, hw = self.half_length_m, self.half_width_m
        return self.to_world(np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]]))

    def signed_distance(self, points_w: np.ndarray) -> np.ndarray:
        """Signed distance (m) from world points (..., 2) to the rectangle: negative inside."""
        q = np.abs(self.to_local(points_w)) - self.half_extents  # (..., 2)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        inside = np.minimum(np.max(q, axis=-1), 0.0)
        return outside + inside

    def inflated(self, margin_m: float) -> Box:
        """The same box with both half extents grown by ``margin_m``."""
        return Box(self.x, self.y, self.theta, self.half_length_m + margin_m, self.half_width_m + margin_m)

    def moved(self, x: float, y: float, theta: float) -> Box:
        return Box(x, y, theta, self.half_length_m, self.half_width_m)


def boxes_from_arrays(poses: np.ndarray, half_extents: np.ndarray) -> list[Box]:
    """Boxes from object poses (N, 3) ``[x_m, y_m, theta_rad]`` and half extents (N, 2)."""
    poses = np.asarray(poses, dtype=np.float64)
    half_extents = np.asarray(half_extents, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"poses must have shape (N, 3), got {poses.shape}")
    if half_extents.shape != (poses.shape[0], 2):
        raise ValueError(f"half_extents must have shape ({poses.shape[0]}, 2), got {half_extents.shape}")
    return [Box(*p, *h) for p, h in zip(poses.tolist(), half_extents.tolist(), strict=True)]


def min_clearance(points_w: np.ndarray, boxes: list[Box]) -> np.ndarray:
    """Smallest signed distance from each point (..., 2) to any of ``boxes`` (inf when empty).

    All boxes at once (the planners call this ~10^4 times per re-plan, and a loop over
    ``Box.signed_distance`` spent most of its time in per-box overhead); the same distance as
    ``Box.signed_distance``, to the last bits of the rotation.
    """
    points_w = np.asarray(points_w, dtype=np.float64)
    if not boxes:
        return np.full(points_w.shape[:-1], np.inf)
    p = np.array([(b.x, b.y, b.theta, b.half_length_m, b.half_width_m) for b in boxes])
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    d = points_w[..., None, :] - p[:, :2]  # (..., B, 2)
    qx = np.abs(d[..., 0] * c + d[..., 1] * s) - p[:, 3]
    qy = np.abs(d[..., 1] * c - d[..., 0] * s) - p[:, 4]
    ox, oy = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
    dist = np.sqrt(ox * ox + oy * oy) + np.minimum(np.maximum(qx, qy), 0.0)
    return dist.min(axis=-1)


def segment_points(a: np.ndarray, b: np.ndarray, spacing_m: float = 0.004) -> np.ndarray:
    """Points along the segment a -> b, both ends included, at most ``spacing_m`` apart, shape (K, 2)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / spacing_m)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a + t * (b - a)


def segment_clear(a: np.ndarray, b: np.ndarray, boxes: list[Box], clearance_m: float) -> bool:
    """True when every point of the segment a -> b keeps at least ``clearance_m`` from every box."""
    if not boxes:
        return True
    return bool(np.all(min_clearance(segment_points(a, b), boxes) >= clearance_m - 1e-9))


def ray_box_exit(box: Box, direction: np.ndarray) -> float:
    """Distance from the box centre to its boundary along the unit ``direction`` (world frame)."""
    d_l = box.axes @ unit(direction)  # direction in the box frame
    with np.errstate(divide="ignore"):
        t = np.where(np.abs(d_l) > 1e-12, box.half_extents / np.abs(d_l), np.inf)
    return float(np.min(t))


def boxes_overlap(a: Box, b: Box) -> bool:
    """Separating-axis test: True when the two rectangles overlap or touch."""
    ca, cb = a.corners(), b.corners()
    for axis in (*a.axes, *b.axes):
        pa, pb = ca @ axis, cb @ axis
        if pa.max() < pb.min() or pb.max() < pa.min():
            return False
    return True


def box_gap(a: Box, b: Box) -> float:
    """Separation distance between two rectangles (m), 0 when they touch or overlap.

    For disjoint convex polygons the closest pair always involves a vertex of one of them, so the
    corner-to-rectangle distances are exact once overlap is ruled out.
    """
    if boxes_overlap(a, b):
        return 0.0
    d_ab = float(np.min(b.signed_distance(a.corners())))
    d_ba = float(np.min(a.signed_distance(b.corners())))
    return max(0.0, min(d_ab, d_ba))
