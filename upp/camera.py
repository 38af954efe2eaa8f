"""Camera geometry without a simulator: the pinhole model, world <-> pixel, rays, the table plane.

Pixels are continuous with (0, 0) at the top-left corner of the image (docs/conventions.md,
Pixels); the camera frame is OpenCV's (x right, y down, z forward). :class:`CameraConfig` holds a
camera's calibration (intrinsics at a reference resolution, pose by position / look-at / up);
:class:`PinholeCamera` and :func:`world_camera` are the numpy model the oracles use, and
:func:`project_normalized` / :func:`back_project_normalized` the torch twins that policies use (in
resolution-independent normalized image coordinates u / W, v / H). The simulator turns the same
numbers into MuJoCo cameras (``upp.sim.camera``); nothing here imports MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from upp.validate import as_float_tuple, check_positive

CAMERA_ATTACH: tuple[str, ...] = ("world", "ee")


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera: intrinsics at a reference resolution (scaled to the render size) and a
    pose given by a position, a point it looks at and an up hint, in the frame it is attached to
    (``"world"`` for the table camera, ``"ee"`` for the wrist camera).

    Defaults: the table camera of docs/conventions.md, Reference rig (a RealSense D435 colour stream, 640x480,
    fx = fy = 617 px, c = (325, 246) px, on the far table corner looking back at the workspace,
    about 38 degrees from vertical).
    """

    ref_width_px: int = 640
    ref_height_px: int = 480
    fx_px: float = 617.0
    fy_px: float = 617.0
    cx_px: float = 325.0
    cy_px: float = 246.0
    pos_m: tuple[float, float, float] = (0.50, 0.31, 0.38)
    lookat_m: tuple[float, float, float] = (0.37, 0.04, 0.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    attach: str = "world"

    def __post_init__(self) -> None:
        for name in ("pos_m", "lookat_m", "up"):
            object.__setattr__(self, name, as_float_tuple(f"CameraConfig.{name}", getattr(self, name), 3))
        check_positive(self, "ref_width_px", "ref_height_px", "fx_px", "fy_px")
        if self.attach not in CAMERA_ATTACH:
            raise ValueError(f"CameraConfig.attach must be one of {list(CAMERA_ATTACH)}, got {self.attach!r}")


def look_at_rotation(pos_m: np.ndarray, lookat_m: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) whose columns are the OpenCV camera axes (right, down, forward) in the
    parent frame, for a camera at ``pos_m`` looking at ``lookat_m`` with ``up`` towards the image top."""
    forward = np.asarray(lookat_m, dtype=np.float64) - np.asarray(pos_m, dtype=np.float64)
    if np.linalg.norm(forward) < 1e-9:
        raise ValueError(f"camera position {pos_m} and look-at point {lookat_m} coincide")
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(right) < 1e-9:
        raise ValueError(f"camera up hint {up} is parallel to the viewing direction {forward}")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return np.stack([right, down, forward], axis=1)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics at an image size (px), continuous pixel convention."""

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    width_px: int
    height_px: int

    @classmethod
    def from_config(cls, cfg: CameraConfig, width_px: int, height_px: int) -> Intrinsics:
        """Scale the reference-resolution intrinsics of ``cfg`` to a ``width_px`` x ``height_px`` render."""
        sx = width_px / cfg.ref_width_px
        sy = height_px / cfg.ref_height_px
        return cls(
            cfg.fx_px * sx, cfg.fy_px * sy, cfg.cx_px * sx, cfg.cy_px * sy, int(width_px), int(height_px)
        )


@dataclass(frozen=True)
class PinholeCamera:
    """A posed pinhole camera: ``rot_cam_to_world`` columns are the camera's right/down/forward axes."""

    intrinsics: Intrinsics
    rot_cam_to_world: np.ndarray  # (3, 3)
    pos_m: np.ndarray  # (3,)

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return (self.intrinsics.width_px, self.intrinsics.height_px)

    def project(self, points_w: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) of world points (..., 3); raises for points behind the camera."""
        p = np.asarray(points_w, dtype=np.float64)
        if p.shape[-1] != 3:
            raise ValueError(f"points must have shape (..., 3), got {p.shape}")
        pc = (p - self.pos_m) @ self.rot_cam_to_world  # (..., 3) in the camera frame
        z = pc[..., 2]
        if np.any(z <= 1e-9):
            raise ValueError("cannot project points at or behind the camera plane")
        k = self.intrinsics
        return np.stack([k.fx_px * pc[..., 0] / z + k.cx_px, k.fy_px * pc[..., 1] / z + k.cy_px], axis=-1)

    def ray(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World ray (origins (..., 3), unit directions (..., 3)) through continuous ``pixels`` (..., 2)."""
        u = np.asarray(pixels, dtype=np.float64)
        if u.shape[-1] != 2 or not np.all(np.isfinite(u)):
            raise ValueError(f"pixels must be finite with shape (..., 2), got {u.shape}")
        k = self.intrinsics
        d_cam = np.stack(
            [(u[..., 0] - k.cx_px) / k.fx_px, (u[..., 1] - k.cy_px) / k.fy_px, np.ones(u.shape[:-1])], -1
        )
        d = d_cam @ self.rot_cam_to_world.T
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return np.broadcast_to(self.pos_m, d.shape).copy(), d

    def pixel_to_table(self, pixels: np.ndarray, z_m: float = 0.0) -> np.ndarray:
        """World xy (..., 2) where the rays through ``pixels`` meet the plane z = ``z_m`` (the
        table top for z = 0): the ``Pos`` oracle. Raises for rays that never reach the plane."""
        origin, d = self.ray(pixels)
        dz = d[..., 2]
        t = (z_m - origin[..., 2]) / np.where(np.abs(dz) < 1e-12, np.nan, dz)
        if not np.all(np.isfinite(t) & (t > 0)):
            raise ValueError(
                f"pixels {np.asarray(pixels).tolist()} look above the horizon of the plane z={z_m}"
            )
        return (origin + t[..., None] * d)[..., :2]

    def in_image(self, pixels: np.ndarray) -> np.ndarray:
        """Bool (...,): the continuous pixel lies inside the image."""
        u = np.asarray(pixels, dtype=np.float64)
        w, h = self.image_size
        return (u[..., 0] >= 0) & (u[..., 0] < w) & (u[..., 1] >= 0) & (u[..., 1] < h)


def world_camera(cfg: CameraConfig, width_px: int, height_px: int) -> PinholeCamera:
    """The pinhole model of a world-attached camera (the table camera) rendering ``width_px`` x ``height_px``."""
    if cfg.attach != "world":
        raise ValueError(f"world_camera needs a camera attached to the world, got attach={cfg.attach!r}")
    rot = look_at_rotation(np.array(cfg.pos_m), np.array(cfg.lookat_m), np.array(cfg.up))
    return PinholeCamera(Intrinsics.from_config(cfg, width_px, height_px), rot, np.array(cfg.pos_m))


def normalized_intrinsics(cfg: CameraConfig) -> tuple[tuple[float, float], tuple[float, float]]:
    """(focal, centre) of ``cfg`` divided by its reference (width, height): resolution independent."""
    w, h = float(cfg.ref_width_px), float(cfg.ref_height_px)
    return (cfg.fx_px / w, cfg.fy_px / h), (cfg.cx_px / w, cfg.cy_px / h)


def project_normalized(
    points_w: Tensor, rot_cam_to_world: Tensor, pos_m: Tensor, focal: Tensor, centre: Tensor
) -> Tensor:
    """Normalized image coordinates (..., 2) of world points (..., 3) (torch; points behind the
    camera are clamped to 1 mm depth, as table points always lie in front of it)."""
    cam = (points_w - pos_m) @ rot_cam_to_world  # (..., 3) in the camera frame
    depth = cam[..., 2:].clamp_min(1e-3)
    return focal * cam[..., :2] / depth + centre


def back_project_normalized(
    uv: Tensor, rot_cam_to_world: Tensor, pos_m: Tensor, focal: Tensor, centre: Tensor, z_m: float
) -> Tensor:
    """World xy (..., 2) on the plane z = ``z_m`` seen at normalized image coordinates ``uv``
    (..., 2): the inverse of :func:`project_normalized` (torch; rays above the horizon are clamped
    so that the result stays finite)."""
    ray_cam = torch.cat([(uv - centre) / focal, torch.ones_like(uv[..., :1])], dim=-1)
    ray = ray_cam @ rot_cam_to_world.T  # (..., 3) world direction
    t = (z_m - pos_m[2]) / ray[..., 2:].clamp_max(-1e-3)
    return pos_m[:2] + t * ray[..., :2]
