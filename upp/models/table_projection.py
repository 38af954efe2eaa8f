"""The table camera's calibration as torch buffers: table points <-> normalized image coordinates.

Shared by the object-pose encoder (which projects poses into the prompt's frame) and the block
detector's training and decoding (which back-projects detected centres onto the table).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import torch
from torch import Tensor, nn

from upp.camera import back_project_normalized, look_at_rotation, project_normalized

CALIBRATION_FIELDS = (
    "pos_m",
    "lookat_m",
    "up",
    "fx_px",
    "fy_px",
    "cx_px",
    "cy_px",
    "ref_width_px",
    "ref_height_px",
)


def camera_tensors(camera: Mapping[str, object] | object) -> dict[str, Tensor]:
    """``rot_cam_to_world`` (3, 3), ``camera_pos_m`` (3,), ``focal`` (2,) and ``centre`` (2,) (the
    normalized pinhole, resolution independent) of a calibration: a mapping with the fields of
    ``upp.camera.CameraConfig``, or a CameraConfig."""
    if dataclasses.is_dataclass(camera):  # an instantiated upp.camera.CameraConfig
        camera = dataclasses.asdict(camera)
    if not isinstance(camera, Mapping):
        raise TypeError(f"camera must be a mapping or a CameraConfig, got {type(camera).__name__}")
    missing = [k for k in CALIBRATION_FIELDS if k not in camera]
    if missing:
        raise KeyError(f"camera calibration is missing {missing}; got {sorted(camera)}")
    rot = look_at_rotation(
        np.asarray(camera["pos_m"], dtype=np.float64),
        np.asarray(camera["lookat_m"], dtype=np.float64),
        np.asarray(camera["up"], dtype=np.float64),
    )  # (3, 3) columns: camera right, down, forward in the world
    w, h = float(camera["ref_width_px"]), float(camera["ref_height_px"])
    # Normalized pinhole: u / W = (fx / W) x_c / z_c + cx / W.
    return {
        "rot_cam_to_world": torch.tensor(rot, dtype=torch.float32),
        "camera_pos_m": torch.tensor(camera["pos_m"], dtype=torch.float32),
        "focal": torch.tensor([float(camera["fx_px"]) / w, float(camera["fy_px"]) / h], dtype=torch.float32),
        "centre": torch.tensor([float(camera["cx_px"]) / w, float(camera["cy_px"]) / h], dtype=torch.float32),
    }


class TableProjection(nn.Module):
    """Table points at ``point_height_m`` <-> normalized image coordinates of the table camera."""

    rot_cam_to_world: Tensor
    camera_pos_m: Tensor
    focal: Tensor
    centre: Tensor

    def __init__(self, camera: Mapping[str, object] | object, point_height_m: float = 0.03) -> None:
        super().__init__()
        for name, value in camera_tensors(camera).items():
            self.register_buffer(name, value)
        self.point_height_m = float(point_height_m)

    def project(self, xy_m: Tensor) -> Tensor:
        """Normalized image coordinates (..., 2) of table points ``xy_m`` (..., 2)."""
        z = torch.full_like(xy_m[..., :1], self.point_height_m)
        points = torch.cat([xy_m, z], dim=-1)
        return project_normalized(points, self.rot_cam_to_world, self.camera_pos_m, self.focal, self.centre)

    def back_project(self, uv: Tensor) -> Tensor:
        """Table points (..., 2) seen at normalized image coordinates ``uv`` (..., 2)."""
        return back_project_normalized(
            uv, self.rot_cam_to_world, self.camera_pos_m, self.focal, self.centre, self.point_height_m
        )
