"""The true planar state an expert acts on (a careful operator who sees the whole table)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upp.sim.geometry import Box, boxes_from_arrays


@dataclass(frozen=True)
class PlanarState:
    """Object poses ``(N, 3)`` [x_m, y_m, theta_rad], footprint half extents ``(N, 2)``
    [half_length_m, half_width_m], and the measured EE position ``(2,)`` and yaw (rad)."""

    object_poses: np.ndarray
    half_extents: np.ndarray
    ee_xy_m: np.ndarray
    ee_yaw_rad: float

    def __post_init__(self) -> None:
        poses = np.asarray(self.object_poses, dtype=np.float64)
        half = np.asarray(self.half_extents, dtype=np.float64)
        ee = np.asarray(self.ee_xy_m, dtype=np.float64).reshape(-1)
        if poses.ndim != 2 or poses.shape[1] != 3 or len(poses) == 0:
            raise ValueError(f"object_poses must have shape (N>=1, 3), got {poses.shape}")
        if half.shape != (len(poses), 2) or np.any(half <= 0):
            raise ValueError(
                f"half_extents must be positive with shape ({len(poses)}, 2), got {half.tolist()}"
            )
        if ee.shape != (2,) or not np.all(np.isfinite(ee)) or not math.isfinite(self.ee_yaw_rad):
            raise ValueError(
                f"EE pose must be finite xy (2,) and yaw, got {ee.tolist()}, {self.ee_yaw_rad!r}"
            )
        if not np.all(np.isfinite(poses)):
            raise ValueError(f"object_poses must be finite, got {poses.tolist()}")
        object.__setattr__(self, "object_poses", poses)
        object.__setattr__(self, "half_extents", half)
        object.__setattr__(self, "ee_xy_m", ee)
        object.__setattr__(self, "ee_yaw_rad", float(self.ee_yaw_rad))

    @property
    def n_objects(self) -> int:
        return len(self.object_poses)

    def box(self, i: int) -> Box:
        return Box(*self.object_poses[i], *self.half_extents[i])

    def boxes(self, exclude: tuple[int, ...] = ()) -> list[Box]:
        keep = [i for i in range(self.n_objects) if i not in exclude]
        return boxes_from_arrays(self.object_poses[keep], self.half_extents[keep])

    def with_pose(self, i: int, x_m: float, y_m: float, theta_rad: float) -> PlanarState:
        """This state with block ``i`` moved to ``(x_m, y_m, theta_rad)`` (what-if planning, tests)."""
        if not 0 <= i < self.n_objects:
            raise IndexError(f"block index must be in [0, {self.n_objects}), got {i}")
        poses = self.object_poses.copy()
        poses[i] = (x_m, y_m, theta_rad)
        return PlanarState(poses, self.half_extents, self.ee_xy_m, self.ee_yaw_rad)


def ee_yaw_from_quat(quat_wxyz: np.ndarray) -> float:
    """Yaw (rad) of a yaw-only quaternion [w, x, y, z] (the EE's planar heading)."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
