"""The simulator's side of the cameras: MJCF attributes that reproduce a pinhole model exactly.

The geometry itself (``CameraConfig``, ``PinholeCamera``, projections) is ``upp.camera``, which needs
no MuJoCo; tests check that rendered pixels agree with ``upp.camera.PinholeCamera.project`` to
within a pixel.
"""

from __future__ import annotations

from upp.camera import Intrinsics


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
