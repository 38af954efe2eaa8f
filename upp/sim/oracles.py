"""The paper's oracles on the initial table image I0 (Sec. III-B).

``Obj(I0, u)``: the object whose image region contains pixel u, read from a segmentation
render of I0. ``Pos(I0, u)``: the table point under pixel u, by casting the camera ray onto the
table plane z = 0. World -> pixel is ``PinholeCamera.project``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from upp.camera import PinholeCamera
from upp.sim.render import BACKGROUND


def pixel_index(u: Sequence[float], width_px: int, height_px: int) -> tuple[int, int]:
    """(row, col) of the pixel containing continuous coordinate ``u = (x, y)``; raises outside the image."""
    if len(u) != 2 or not all(math.isfinite(float(c)) for c in u):
        raise ValueError(f"pixel must be two finite coordinates (x, y), got {u!r}")
    col, row = math.floor(float(u[0])), math.floor(float(u[1]))
    if not (0 <= col < width_px and 0 <= row < height_px):
        raise ValueError(f"pixel {tuple(u)} lies outside the {width_px}x{height_px} image")
    return row, col


def obj_oracle(segmentation: np.ndarray, u: Sequence[float]) -> int | None:
    """``Obj(I0, u)``: index of the object seen at pixel ``u`` in ``segmentation`` (H, W), or None
    when ``u`` shows the table or the robot."""
    seg = np.asarray(segmentation)
    if seg.ndim != 2:
        raise ValueError(f"segmentation must be an (H, W) object-index image, got shape {seg.shape}")
    row, col = pixel_index(u, seg.shape[1], seg.shape[0])
    idx = int(seg[row, col])
    return None if idx == BACKGROUND else idx


def pos_oracle(camera: PinholeCamera, u: Sequence[float]) -> np.ndarray:
    """``Pos(I0, u)``: world xy (2,) of the table point (z = 0) whose projection is pixel ``u``."""
    return camera.pixel_to_table(np.asarray(u, dtype=np.float64))
