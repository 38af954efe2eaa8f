"""A top-down height map and label map from the table camera's depth and segmentation renders.

Every pixel's depth (MuJoCo's, along the optical axis; the D435 gives the same) is back-projected
with the camera's pinhole model (:class:`upp.camera.PinholeCamera`) to a world point, and the
points are binned into a :class:`~upp.clean.graspability.TopGrid`, keeping the highest point of
each cell and the object label seen there. The camera looks 38 degrees from vertical, so the table
behind a block (about 23 mm for a 30 mm block) is hidden: cells that no pixel reaches are taken
as table (height 0, no label), since a block's top face, which the camera sees whole, already
gives its footprint. Cells hidden behind a few-pixel gap are first closed from their neighbours.
"""

from __future__ import annotations

import cv2
import numpy as np

from upp.camera import PinholeCamera
from upp.clean.graspability import NO_LABEL, TopGrid

MAX_HEIGHT_M = 0.3
"""Points higher than this (the gripper's wrist, the camera's own view of nothing) are dropped."""


def back_project_depth(depth_m: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    """World points (H, W, 3) of a depth image (H, W) (m along the optical axis) at pixel centres."""
    depth = np.asarray(depth_m, dtype=np.float64)
    w, h = camera.image_size
    if depth.shape != (h, w):
        raise ValueError(f"depth must have the camera's shape {(h, w)}, got {depth.shape}")
    u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    origin, d = camera.ray(np.stack([u, v], -1))
    along = d @ camera.rot_cam_to_world[:, 2]  # cos of each ray to the optical axis
    return origin + (depth / along)[..., None] * d


def top_down_maps(
    depth_m: np.ndarray, segmentation: np.ndarray, camera: PinholeCamera, grid: TopGrid
) -> tuple[np.ndarray, np.ndarray]:
    """(height (n_x, n_y) float32 m above the table, labels (n_x, n_y) int16, ``NO_LABEL`` where
    no object is seen) on ``grid``."""
    pts = back_project_depth(depth_m, camera).reshape(-1, 3)
    seg = np.asarray(segmentation).reshape(-1)
    if seg.shape[0] != pts.shape[0]:
        raise ValueError(
            f"segmentation must have the depth's shape {np.shape(depth_m)}, got {np.shape(segmentation)}"
        )
    cells = grid.cell_of(pts[:, :2])
    ok = (
        np.all(cells >= 0, axis=1)
        & (cells[:, 0] < grid.shape[0])
        & (cells[:, 1] < grid.shape[1])
        & np.isfinite(pts[:, 2])
        & (pts[:, 2] < MAX_HEIGHT_M)
    )
    z = np.maximum(pts[ok, 2], 0.0)
    cells, lab = cells[ok], seg[ok]
    order = np.argsort(z, kind="stable")  # later (higher) points overwrite lower ones in a cell
    height = np.full(grid.shape, np.nan, np.float32)
    labels = np.full(grid.shape, NO_LABEL, np.int16)
    height[cells[order, 0], cells[order, 1]] = z[order]
    labels[cells[order, 0], cells[order, 1]] = lab[order]
    seen = np.isfinite(height)
    filled = np.where(seen, height, 0.0).astype(np.float32)
    closed = cv2.dilate(filled, np.ones((3, 3), np.uint8))
    closed_labels = cv2.dilate(labels.astype(np.float32) + 1, np.ones((3, 3), np.uint8)).astype(np.int16) - 1
    small_gap = ~seen  # a cell most of whose neighbours are seen: a sampling gap, not a shadow & (cv2.blur(seen.astype(np.float32), (3, 3)) >= 5 / 9)
    height = np.where(small_gap, closed, filled)
    labels = np.where(small_gap, closed_labels, labels)
    return height.astype(np.float32), labels.astype(np.int16)
