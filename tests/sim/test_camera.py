"""World <-> pixel <-> table point, and agreement of the pinhole model with MuJoCo's renders."""

from __future__ import annotations

import numpy as np
import pytest

from upp.camera import CameraConfig, Intrinsics, PinholeCamera, world_camera
from upp.sim import ObjectSpec, PushEnv, SceneSpec, TaskSpec
from upp.sim.camera import mujoco_camera_attributes
from upp.sim.scenes import box_corners


def _table_camera() -> PinholeCamera:
    return world_camera(CameraConfig(), 320, 240)


def _visible_table_points(cam: PinholeCamera, n: int = 400) -> np.ndarray:
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0.15, 0.45, n), rng.uniform(-0.30, 0.30, n), np.zeros(n)])
    return pts[cam.in_image(cam.project(pts))]


def test_intrinsics_scale_with_resolution():
    k = Intrinsics.from_config(CameraConfig(), 320, 240)
    assert (k.fx_px, k.fy_px, k.cx_px, k.cy_px) == (308.5, 308.5, 162.5, 123.0)


def test_principal_ray_meets_the_lookat_point():
    cam = _table_camera()
    np.testing.assert_allclose(cam.project(np.array([0.37, 0.04, 0.0])), [162.5, 123.0], atol=1e-9)
    _, d = cam.ray(np.array([162.5, 123.0]))
    c = CameraConfig()
    expected = np.subtract(c.lookat_m, c.pos_m)
    np.testing.assert_allclose(d, expected / np.linalg.norm(expected), atol=1e-12)


def test_world_pixel_table_round_trip_within_2mm():
    cam = _table_camera()
    pts = _visible_table_points(cam)
    assert len(pts) > 100
    uv = cam.project(pts)
    err = np.linalg.norm(cam.pixel_to_table(uv) - pts[:, :2], axis=1)
    assert err.max() < 0.002 and err.max() < 1e-9, err.max()


def test_pixel_centre_maps_within_the_pixels_table_footprint():
    """Clicking a whole pixel costs at most the pixel's footprint on the table (1-4 mm at 320x240)."""
    cam = _table_camera()
    pts = _visible_table_points(cam)
    uv = cam.project(pts)
    centres = np.floor(uv) + 0.5
    err = np.linalg.norm(cam.pixel_to_table(centres) - pts[:, :2], axis=1)
    corners = centres[:, None, :] + np.array([[-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5], [0.5, 0.5]])
    footprint = np.linalg.norm(
        cam.pixel_to_table(corners) - cam.pixel_to_table(centres)[:, None], axis=2
    ).max(1)
    assert np.all(err <= footprint + 1e-9)
    assert footprint.max() < 0.004


def test_points_behind_the_camera_and_rays_above_the_horizon_are_errors():
    cam = _table_camera()
    with pytest.raises(ValueError, match="behind"):
        cam.project(np.array([1.0, 1.0, 0.0]))
    up = cam.project(np.array([0.37, 0.04, 0.0]))
    with pytest.raises(ValueError, match="horizon"):
        cam.pixel_to_table(up, z_m=0.5)  # the plane above the camera


def test_mujoco_attributes_encode_the_principal_point_offset():
    attrs = mujoco_camera_attributes(Intrinsics(300.0, 310.0, 150.0, 100.0, 320, 240))
    assert attrs["principalpixel"] == [10.0, 20.0]
    assert attrs["focalpixel"] == [300.0, 310.0]


@pytest.mark.parametrize("pose", [(0.30, 0.0, 0.4), (0.40, 0.12, -1.1), (0.25, -0.10, 2.0)])
def test_rendered_silhouette_matches_projected_box(env: PushEnv, pose):
    """The segmentation render and ``project`` agree to a pixel, principal point included."""
    obj = ObjectSpec(*pose)
    scene = SceneSpec((obj,), TaskSpec("displacement", 0, goal_xy_m=(0.3, 0.0)), ee_start_xy_m=(0.17, 0.25))
    env.reset(seed=0, options={"scene": scene})
    seg = env.initial_segmentation
    rows, cols = np.nonzero(seg == 0)
    uv = env.table_camera.project(box_corners(obj))
    np.testing.assert_allclose([cols.min(), rows.min()], uv.min(0), atol=1.0)
    np.testing.assert_allclose([cols.max() + 1, rows.max() + 1], uv.max(0), atol=1.0)


def test_env_camera_model_equals_configured_camera(env: PushEnv):
    env.reset(seed=0)
    cam = _table_camera()
    np.testing.assert_allclose(env.table_camera.rot_cam_to_world, cam.rot_cam_to_world, atol=1e-6)
    np.testing.assert_allclose(env.table_camera.pos_m, cam.pos_m, atol=1e-9)


def test_wrist_camera_sees_the_fingertips_at_the_bottom(env: PushEnv):
    env.reset(seed=0)
    tips = env.wrist_camera().project(env.fingertip_positions())
    w, h = env.config.image_size
    assert np.all((tips[:, 0] > 0.3 * w) & (tips[:, 0] < 0.7 * w)), tips
    assert np.all((tips[:, 1] > 0.75 * h) & (tips[:, 1] < h)), tips
