"""PushEnv: determinism, pushing physics, the planar constraint, clipping reports, episode flow."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from upp import keys
from upp.prompt import Prompt
from upp.sim import ERROR_KEYS, EnvConfig, ObjectSpec, PushEnv, RenderConfig, SceneSpec, TaskSpec, yaw_quat
from upp.sim.geometry import quat_to_mat

from .conftest import push_scene


def _pose(x: float, y: float, yaw: float = 0.0, z: float = 0.008) -> np.ndarray:
    return np.array([x, y, z, *yaw_quat(yaw)])


def test_observation_matches_the_space(env: PushEnv):
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert obs[keys.IMAGE_TABLE].shape == (240, 320, 3) and obs[keys.IMAGE_TABLE].dtype == np.uint8
    assert obs[keys.STATE].shape == (7,) and obs[keys.STATE].dtype == np.float32
    n = env.scene.n_objects
    assert info["object_poses"].shape == (n, 3) and info["tipped"].shape == (n,)
    assert isinstance(info["prompt"], Prompt) and info["prompt"].image_size == (320, 240)
    assert info["tick"] == 0 and not info["success"] and info["failure"] == ""


INFO_KEYS = {
    "object_poses",
    "tipped",
    "off_table",
    "prompt",
    "task",
    "success",
    "failure",
    "errors",
    "tick",
    "max_ticks",
}


def test_info_carries_exactly_the_documented_keys(env: PushEnv):
    _, info = env.reset(seed=4)
    assert set(info) == INFO_KEYS
    assert set(info["errors"]) == set(ERROR_KEYS[info["task"].task])
    *_, info = env.step(env.ee_target())
    assert set(info) == INFO_KEYS | {"action_applied", "action_changed"}
    assert set(info["action_changed"]) == {
        "height",
        "tilt",
        "workspace",
        "step",
        "yaw_step",
        "quaternion_norm",
    }


def test_same_seed_same_scene_and_observations():
    a, b = PushEnv(), PushEnv()
    try:
        oa, ia = a.reset(seed=11)
        ob, ib = b.reset(seed=11)
        assert a.scene == b.scene and ia["prompt"] == ib["prompt"]
        for k in keys.CAMERAS:
            np.testing.assert_array_equal(oa[k], ob[k])
        rng = np.random.default_rng(0)
        for _ in range(5):
            act = _pose(*(a.ee_target()[:2] + rng.uniform(-0.02, 0.02, 2)))
            oa, *_ = a.step(act)
            ob, *_ = b.step(act)
        for k in (*keys.CAMERAS, keys.STATE):
            np.testing.assert_array_equal(oa[k], ob[k])
        np.testing.assert_array_equal(a.object_poses(), b.object_poses())
        b.reset(seed=12)
        assert b.scene != a.scene
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("theta", [math.pi / 2, 0.0])
def test_straight_push_moves_the_block_along_the_push(env: PushEnv, theta: float):
    env.reset(seed=0, options={"scene": push_scene(theta_rad=theta)})
    p0 = env.object_poses()[0]
    heights = []
    for k in range(1, 16):
        *_, info = env.step_state(_pose(0.20 + 0.01 * k, 0.0))
        heights.append(env.ee_pose()[2])
        assert not info["tipped"].any() and info["failure"] == ""
    d = env.object_poses()[0] - p0
    obj, g = env.scene.objects[0], env.config.gripper
    half_x = 0.5 * (abs(math.cos(theta)) * obj.size_m[0] + abs(math.sin(theta)) * obj.size_m[1])
    gap = (obj.x_m - half_x) - (0.20 + 0.5 * g.finger_width_m)
    assert abs(d[0] - (0.15 - gap)) < 0.006, d  # travel minus the initial gap, less the weld lag
    assert abs(d[1]) < 0.003 and abs(math.remainder(d[2], math.pi)) < 0.05, d
    np.testing.assert_allclose(heights, 0.008, atol=1e-3)


def test_end_effector_stays_planar_under_contact(env: PushEnv):
    """Height and tilt stay fixed while the gripper pushes a heavy, grippy block sideways and turns."""
    env.reset(seed=0, options={"scene": push_scene(mass_kg=0.13, friction=0.7)})
    for k in range(1, 21):
        env.step_state(_pose(0.20 + 0.008 * k, 0.004 * k, yaw=0.03 * k, z=0.05))
        pose = env.ee_pose()
        assert abs(pose[2] - 0.008) < 1e-3
        tool_axis = quat_to_mat(pose[3:])[:, 2]
        assert math.degrees(math.acos(min(1.0, tool_axis[2]))) < 1.0


def test_projection_and_clipping_are_reported(env: PushEnv):
    env.reset(seed=0, options={"scene": push_scene()})
    _, _, _, _, info = env.step_state(_pose(0.20, 0.0))
    assert not any(info["action_changed"].values())
    np.testing.assert_allclose(info["action_applied"], _pose(0.20, 0.0), atol=1e-12)

    _, _, _, _, info = env.step_state(_pose(0.20, 0.0, z=0.10))
    assert info["action_changed"]["height"] and info["action_applied"][2] == 0.008

    # Outside the workspace in y: clipped to the border, then limited to one max step.
    _, _, _, _, info = env.step_state(_pose(0.20, -0.9))
    changed, applied = info["action_changed"], info["action_applied"]
    assert changed["workspace"] and changed["step"]
    np.testing.assert_allclose(applied[:2], [0.20, -0.02], atol=1e-12)

    tilted = np.array([0.20, -0.02, 0.008, math.cos(0.2), math.sin(0.2), 0.0, 0.0])
    _, _, _, _, info = env.step_state(tilted)
    assert info["action_changed"]["tilt"] and not info["action_changed"]["step"]
    np.testing.assert_allclose(info["action_applied"][3:], [1, 0, 0, 0], atol=1e-12)

    _, _, _, _, info = env.step_state(np.concatenate([_pose(0.20, -0.02)[:3], 3 * yaw_quat(1.0)]))
    assert info["action_changed"]["quaternion_norm"] and info["action_changed"]["yaw_step"]
    np.testing.assert_allclose(info["action_applied"][3:], yaw_quat(env.config.max_yaw_step_rad), atol=1e-12)


def test_workspace_border_is_reached_and_held(env: PushEnv):
    env.reset(seed=0, options={"scene": push_scene(y_m=0.2)})
    for _ in range(35):  # 0.56 m at 2 cm a tick
        _, _, _, _, info = env.step_state(_pose(0.9, -0.9))
    assert info["action_changed"]["workspace"]
    np.testing.assert_allclose(info["action_applied"][:2], [0.45, -0.30], atol=1e-12)
    np.testing.assert_allclose(env.ee_pose()[:2], [0.45, -0.30], atol=3e-3)


def test_bad_actions_and_calls_are_errors(env: PushEnv):
    env.reset(seed=0, options={"scene": push_scene()})
    with pytest.raises(ValueError, match="7 finite"):
        env.step(np.zeros(6))
    with pytest.raises(ValueError, match="7 finite"):
        env.step(np.array([0.2, 0, 0.008, np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="non-zero norm"):
        env.step(np.array([0.2, 0, 0.008, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(seed=0, options={"scenes": None})
    fresh = PushEnv()
    with pytest.raises(RuntimeError, match="reset"):
        fresh.step(_pose(0.2, 0.0))
    fresh.close()


def test_given_prompt_defines_the_task(env: PushEnv):
    objs = (ObjectSpec(0.30, -0.05, 0.3), ObjectSpec(0.36, 0.10, 1.2))
    scene = SceneSpec(objs, TaskSpec("grouping", 0, target_index=1), ee_start_xy_m=(0.17, 0.25))
    env.reset(seed=0, options={"scene": scene})
    cam = env.table_camera
    u_a = tuple(cam.project(np.array([0.30, -0.05, 0.03])))
    u_b = tuple(cam.project(np.array([0.36, 0.10, 0.03])))
    _, info = env.reset(seed=0, options={"scene": scene, "prompt": Prompt("grouping", u_b, u_a, (320, 240))})
    assert info["task"] == TaskSpec("grouping", 1, target_index=0)  # reversed by the prompt
    goal_u = tuple(cam.project(np.array([0.40, -0.15, 0.0])))
    _, info = env.reset(
        seed=0, options={"scene": scene, "prompt": Prompt("displacement", u_a, goal_u, (320, 240))}
    )
    assert info["task"].source_index == 0
    np.testing.assert_allclose(info["task"].goal_xy_m, (0.40, -0.15), atol=1e-9)
    table = tuple(cam.project(np.array([0.42, -0.25, 0.0])))
    with pytest.raises(ValueError, match="no object"):
        env.reset(seed=0, options={"scene": scene, "prompt": Prompt("grouping", table, u_a, (320, 240))})
    with pytest.raises(ValueError, match="does not match"):
        env.reset(seed=0, options={"scene": scene, "prompt": Prompt("grouping", u_a, u_b, (640, 480))})
    with pytest.raises(RuntimeError, match="reset"):  # a failed reset leaves no half-made episode
        env.step(_pose(0.2, 0.0))
    with pytest.raises(RuntimeError, match="reset"):
        _ = env.task


def _block_pixel(env: PushEnv) -> tuple[float, float]:
    """u1 on the block of ``push_scene`` (after a reset with it)."""
    return tuple(env.table_camera.project(np.array([0.30, 0.0, 0.03])))


def test_a_displacement_goal_off_the_image_never_reaches_the_env(env: PushEnv):
    """Issue 18: u2 = (160, -200) on a 320x240 image used to put the goal metres off the table."""
    env.reset(seed=0, options={"scene": push_scene()})
    with pytest.raises(ValueError, match=r"u2=\(160.0, -200.0\) lies outside the 320x240 image"):
        env.reset(
            seed=0,
            options={
                "scene": push_scene(),
                "prompt": Prompt("displacement", _block_pixel(env), (160.0, -200.0), (320, 240)),
            },
        )


def test_a_displacement_goal_off_the_table_is_rejected(env: PushEnv):
    env.reset(seed=0, options={"scene": push_scene()})
    corner = (319.0, 1.0)  # the image's top-right corner looks past the table's near edge (x < -0.05 m)
    prompt = Prompt("displacement", _block_pixel(env), corner, (320, 240))
    with pytest.raises(
        ValueError, match=r"u2=\(319.0, 1.0\) points at .* off the table top x in \[-0.05, 0.65\]"
    ):
        env.reset(seed=0, options={"scene": push_scene(), "prompt": prompt})
    with pytest.raises(RuntimeError, match="reset"):
        _ = env.task


@pytest.mark.parametrize(
    ("seed", "options", "match"),
    [
        (-1, None, "reset seed must be None or an integer >= 0, got -1"),
        (2.5, None, "reset seed .* got 2.5"),
        (True, None, "reset seed .* got True"),
        ("3", None, "reset seed .* got '3'"),
        (0, {"prompt_kind": "gpt"}, r"options\['prompt_kind'\] must be one of \['human', 'vlm'\], got 'gpt'"),
        (0, {"prompt_kind": 1}, r"options\['prompt_kind'\]"),
        (0, [("prompt_kind", "vlm")], "reset options must be a mapping"),
        (0, {"prompt": (1.0, 2.0)}, r"options\['prompt'\] must be an upp.prompt.Prompt"),
    ],
)
def test_bad_reset_arguments_name_the_argument(env: PushEnv, seed, options, match):
    with pytest.raises(ValueError, match=match):
        env.reset(seed=seed, options=options)


def test_success_terminates_and_time_limit_truncates():
    env = PushEnv(EnvConfig(time_limit_s=0.5))
    try:
        env.reset(seed=0, options={"scene": push_scene()})
        for k in range(1, 6):
            _, reward, terminated, truncated, _ = env.step_state(_pose(0.20, 0.002 * k))
        assert truncated and not terminated and reward == 0.0
        with pytest.raises(RuntimeError, match="over"):
            env.step_state(_pose(0.2, 0.0))

        scene = push_scene(x_m=0.26)  # 4 cm short of the goal, 3.4 cm ahead of the fingers
        scene = SceneSpec(
            scene.objects, TaskSpec("displacement", 0, goal_xy_m=(0.30, 0.0)), scene.ee_start_xy_m
        )
        _, info = env.reset(seed=0, options={"scene": scene})
        u2_goal = env.pos(info["prompt"].u2)
        assert not info["success"] and np.linalg.norm(u2_goal - [0.30, 0.0]) < 0.01
        for k in range(1, 6):
            _, reward, terminated, truncated, info = env.step_state(_pose(0.20 + 0.02 * k, 0.0))
            if terminated:
                break
        assert terminated and info["success"] and reward == 1.0
    finally:
        env.close()


def test_render_mode_rgb_array_shows_both_cameras():
    env = PushEnv(render_mode="rgb_array")
    try:
        obs, _ = env.reset(seed=2)
        frame = env.render()
        assert frame.shape == (240, 640, 3)
        np.testing.assert_array_equal(frame[:, :320], obs[keys.IMAGE_TABLE])
    finally:
        env.close()


def test_shadows_and_antialiasing_are_options(env: PushEnv):
    plain = env.reset(seed=3)[0][keys.IMAGE_TABLE].astype(int)
    for render in (RenderConfig(shadows=True), RenderConfig(antialias=True)):
        other = PushEnv(EnvConfig(render=render))
        try:
            img = other.reset(seed=3)[0][keys.IMAGE_TABLE].astype(int)
        finally:
            other.close()
        changed = (np.abs(img - plain).sum(axis=2) > 30).mean()
        assert 0.001 < changed < 0.2, (render, changed)  # shadows / smoothed edges, same scene


def test_a_process_that_rendered_can_still_load_a_policy():
    """torchvision's compiled ops segfault when first loaded after a Mesa EGL context: the renderer
    loads them first (upp.sim.render.load_torchvision_ops_first)."""
    code = "from upp.sim.env import PushEnv\nPushEnv().reset(seed=0)\nimport torchvision.ops\nprint('ok')\n"
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert res.returncode == 0 and res.stdout.strip() == "ok", (res.returncode, res.stderr[-2000:])
