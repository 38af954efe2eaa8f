"""Pinhole camera model: world <-> pixel, rays, and the table-plane intersection behind ``Pos``.

Pixels are continuous with (0, 0) at the top-left corner of the image (see ``upp.sim``); the
camera frame is OpenCV's (x right, y down, z forward). The same numbers configure the MuJoCo
camera (``mujoco_camera_attributes``), and tests check that rendered pixels agree with
``project`` to within a pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from upp.sim.config import CameraConfig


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


def mujoco_camera_attributes(intr: Intrinsics) -> dict[str, list[float]]:
    """MJCF camera attributes reproducing ``intr`` exactly (MuJoCo >= 3.0).

    MuJoCo takes the focal length and the principal-point offset from the image centre in
    length units on a sensor of ``sensorsize``; only ratios matter, so the sensor is given one
    unit per pixel (scaled by 1e-5 m). MuJoCo measures the offset with the opposite sign of
    OpenCV's (c - centre) on both axes, which the tests pin against rendered pixels.
    """
    pitch = 1e-5
    w, h = intr.width_px, intr.height_px
    return {
        "resolution": [float(w), float(h)],
        "sensorsize": [w * pitch, h * pitch],
        "focalpixel": [intr.fx_px, intr.fy_px],
        "principalpixel": [w / 2.0 - intr.cx_px, h / 2.0 - intr.cy_px],
    }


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
