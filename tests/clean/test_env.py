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
