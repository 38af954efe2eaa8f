"""The cleaning rig in MuJoCo: grasps that physics decides, and the rendered height map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.clean.conftest import make_scene
from upp.clean.env import CleanEnv
from upp.clean.graspability import TopGrid, block_height_map
from upp.clean.heightmap import back_project_depth, top_down_maps


def test_the_jaws_are_dynamic_actuated_bodies_never_children_of_the_mocap_body(env: CleanEnv) -> None:
    env.reset(seed=0, options={"scene": make_scene([(0.30, -0.05, 0.0), (0.30, 0.08, 0.0)])})
    m = env.model
    assert env.opening() == pytest.approx(env.config.gripper.finger_gap_m, rel=0.05)
    for name in ("finger_left_body", "finger_right_body"):
        body = m.body(name)
        parent = m.body(int(body.parentid[0]))
        assert m.body_mocapid[body.id] == -1 and m.body_mocapid[parent.id] == -1  # dynamic, on a dynamic palm
        assert m.jnt_type[body.jntadr[0]] == 2  # slide
    assert m.nu == 2 and np.allclose(np.abs(m.actuator_forcerange), env.clean.grip_force_n)
    env.set_opening(0.109, wait_s=0.5)
    assert env.opening() == pytest.approx(0.109, rel=0.03)


def test_a_grasp_of_two_aligned_blocks_lifts_and_delivers_both(env: CleanEnv) -> None:
    env.reset(seed=0, options={"scene": make_scene([(0.30, -0.02, 0.05), (0.30, 0.02, 0.05)])})
    delivered = env.grasp_and_deliver(0.30, 0.0, 0.05, 0.09)
    assert delivered.tolist() == [True, True]
    assert env.on_table().tolist() == [False, False]


def test_a_grasp_of_two_crossed_blocks_lifts_one(env: CleanEnv) -> None:
    env.reset(seed=0, options={"scene": make_scene([(0.30, -0.02, 0.0), (0.30, 0.035, math.pi / 4)])})
    delivered = env.grasp_and_deliver(0.30, 0.0, 0.0, 0.10)
    assert delivered.sum() == 1
    assert env.on_table().sum() == 1


def test_an_empty_grasp_delivers_nothing_and_the_gripper_returns_home(env: CleanEnv) -> None:
    env.reset(seed=0, options={"scene": make_scene([(0.30, -0.10, 0.0), (0.30, 0.10, 0.0)])})
    assert not env.grasp_and_deliver(0.40, 0.0, 0.0, 0.05).any()
    np.testing.assert_allclose(env.ee_pose()[:3], [0.17, 0.0, env.config.ee_height_m], atol=3e-3)
    assert env.opening() == pytest.approx(env.config.gripper.finger_gap_m, rel=0.1)
    with pytest.raises(ValueError, match="opening"):
        env.grasp_and_deliver(0.30, 0.0, 0.0, 0.2)


def test_the_height_map_from_the_depth_render_matches_the_true_blocks(env: CleanEnv) -> None:
    poses = [(0.30, -0.02, 0.0), (0.36, 0.12, 1.0), (0.24, -0.15, 2.0)]
    env.reset(seed=0, options={"scene": make_scene(poses)})
    depth, seg = env.depth_and_segmentation()
    table = back_project_depth(depth, env.table_camera)[seg < 0]
    assert np.median(np.abs(table[:, 2][table[:, 2] < 0.005])) < 1e-3  # the table back-projects onto z = 0
    grid = TopGrid.covering((0.12, 0.48), (-0.32, 0.32), 0.0025)
    height, labels = top_down_maps(depth, seg, env.table_camera, grid)
    _, true_l = block_height_map(grid, [(*p, 0.12, 0.03, 0.03) for p in poses])
    for k in range(3):
        a, b = labels == k, true_l == k
        assert (a & b).sum() / (a | b).sum() > 0.75  # IoU of each footprint
    top = (true_l >= 0) & (labels == true_l)
    assert np.median(np.abs(height[top] - 0.03)) < 2e-3


def test_a_camera_pusher_sees_the_same_cameras_at_its_own_image_size(env: CleanEnv) -> None:
    # The rig renders at 240 x 320 for planning and the height map; a policy trained on 96 x 128
    # frames gets its own renders of the same cameras (the full render, area-downsampled, agrees).
    import cv2

    from upp import keys
    from upp.clean.primitives import Pusher
    from upp.prompt import Prompt
    from upp.runtime.loading import load_policy_file

    env.reset(seed=0, options={"scene": make_scene([(0.30, -0.08, 0.0), (0.30, 0.06, 0.3)])})
    full, small = env.observe(), env.observe_at((96, 128))
    assert full[keys.IMAGE_TABLE].shape == (240, 320, 3) and small[keys.IMAGE_TABLE].shape == (96, 128, 3)
    assert small[keys.IMAGE_WRIST].shape == (96, 128, 3)
    shrunk = cv2.resize(full[keys.IMAGE_TABLE], (128, 96), interpolation=cv2.INTER_AREA).astype(float)
    assert np.abs(shrunk - small[keys.IMAGE_TABLE]).mean() < 8.0  # same view, not another camera
    assert np.abs(shrunk - small[keys.IMAGE_WRIST]).mean() > 8.0  # (the wrist camera differs)
    assert np.array_equal(env.observe_at((240, 320))[keys.IMAGE_TABLE], full[keys.IMAGE_TABLE])
    with pytest.raises(ValueError, match="image_hw"):
        env.observe_at((0, 128))
    # The shipped camera-only policy pushes on the rig through these renders.
    pusher = Pusher(load_policy_file("cpu_tf2_cam"))
    cam = env.table_camera
    u1, u2 = (tuple(cam.project(np.array([0.30, y, 0.03]))) for y in (-0.08, 0.06))
    prompt = Prompt("grouping", u1, u2, env.config.image_size)
    env.begin_group(prompt, 5)
    pusher.begin_episode(0)
    pusher.reset(prompt, env)
    action = pusher.act(env)
    assert action.shape == env.action_space.shape and np.isfinite(action).all()
