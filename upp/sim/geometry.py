"""Planar geometry helpers: yaw quaternions, angle wrapping, cuboid footprints and their overlap.

Quaternions are ``[w, x, y, z]`` (w first), as in MuJoCo and docs/conventions.md (Frames).
"""

from __future__ import annotations

import math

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
