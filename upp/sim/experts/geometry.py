"""Planar geometry for the scripted experts: oriented boxes on the table plane.

Everything here is a pure function of planar poses ``(x_m, y_m, theta_rad)`` and box half extents
``(half_length_m, half_width_m)`` along the box's own x and y axes. A cuboid's yaw is symmetric
modulo pi, which :func:`angle_diff_mod_pi` encodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    """Smallest signed distance from each point (..., 2) to any of ``boxes`` (inf when empty)."""
    points_w = np.asarray(points_w, dtype=np.float64)
    out = np.full(points_w.shape[:-1], np.inf)
    for b in boxes:
        out = np.minimum(out, b.signed_distance(points_w))
    return out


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
