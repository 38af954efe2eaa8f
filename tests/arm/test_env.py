"""ArmPushEnv and ArmSim: PushEnv's interface, the arm's dynamics, IK holds, joint-level control."""

from __future__ import annotations

import numpy as np
import pytest

from upp import keys
from upp.arm import kinematics as k
from upp.arm.config import ArmEnvConfig
from upp.arm.env import ArmPushEnv
from upp.arm.sim import ArmSim
from upp.sim import make_env
from upp.sim.config import EnvConfig
from upp.sim.env import PushEnv
from upp.sim.spec import ObjectSpec, SceneSpec, TaskSpec


def _scene(ee_xy=(0.18, 0.0), obj_xy=(0.30, 0.0)) -> SceneSpec:
    return SceneSpec(
        (ObjectSpec(obj_xy[0], obj_xy[1], np.pi / 2),),
        TaskSpec("displacement", 0, goal_xy_m=(0.42, -0.22)),
        ee_start_xy_m=ee_xy,
    )


@pytest.fixture(scope="module")
def arm_env():
    env = ArmPushEnv(ArmEnvConfig())
    yield env
    env.close()


def test_spaces_equal_pushenvs_and_make_env_dispatches_on_the_config():
    push = make_env(EnvConfig())
    arm = make_env(ArmEnvConfig(image_width_px=64, image_height_px=48))
    try:
        assert type(push) is PushEnv and type(arm) is ArmPushEnv
        small = PushEnv(EnvConfig(image_width_px=64, image_height_px=48))
        assert arm.observation_space == small.observation_space
        assert arm.action_space == small.action_space
        assert ArmPushEnv().observation_space == push.observation_space
    finally:
        push.close()
        arm.close()
    with pytest.raises(ValueError, match="ArmEnvConfig"):
        ArmPushEnv(EnvConfig())


def test_reset_matches_pushenv_start_pose_and_images(arm_env):
    push = PushEnv(EnvConfig())
    try:
        obs_p, info_p = push.reset(seed=3, options={"scene": _scene()})
        obs_a, info_a = arm_env.reset(seed=3, options={"scene": _scene()})
    finally:
        push.close()
    assert set(obs_a) == set(obs_p)
    for key in obs_p:
        assert obs_a[key].shape == obs_p[key].shape and obs_a[key].dtype == obs_p[key].dtype
    assert np.allclose(obs_a[keys.STATE], obs_p[keys.STATE], atol=1e-4)
    assert info_a["prompt"] == info_p["prompt"] and info_a["task"] == info_p["task"]
    # The arm's links stay out of the table camera's view; the gripper looks the same.
    diff = np.abs(obs_a[keys.IMAGE_TABLE].astype(int) - obs_p[keys.IMAGE_TABLE]).mean()
    assert diff < 5.0, diff
    wrist = np.abs(obs_a[keys.IMAGE_WRIST].astype(int) - obs_p[keys.IMAGE_WRIST]).mean()
    assert wrist < 5.0, wrist


def test_a_short_episode_follows_the_commands_through_the_arm(arm_env):
    obs, _ = arm_env.reset(seed=0, options={"scene": _scene()})
    action = obs[keys.STATE].astype(np.float64)
    for _ in range(15):
        action[0] += 0.015  # 15 cm/s along +x: into the block
        obs, _, _, _, info = arm_env.step(action)
        assert info["ik"]["ok"] and not info["action_changed"]["ik_hold"]
        assert np.linalg.norm(obs[keys.STATE][:2] - arm_env.ee_target()[:2]) < 3e-3  # tracking lag
        assert abs(obs[keys.STATE][2] - 0.008) < 1e-3
    assert obs[keys.STATE][0] == pytest.approx(0.18 + 15 * 0.015, abs=3e-3)
    assert info["object_poses"][0, 0] > 0.31  # the arm pushed the block
    q = arm_env.joint_positions()
    assert q.shape == (7,) and np.all(q[:6] >= k.JOINT_LOWER_RAD) and np.all(q[:6] <= k.JOINT_UPPER_RAD)


def test_unreachable_yaw_jump_holds_the_arm(arm_env):
    obs, _ = arm_env.reset(seed=0, options={"scene": _scene()})
    cfg = arm_env.config
    tight = ArmEnvConfig(arm=type(cfg.arm)(ik=type(cfg.arm.ik)(max_joint_step_rad=0.05)))
    env = ArmPushEnv(tight)
    try:
        obs, _ = env.reset(seed=0, options={"scene": _scene()})
        before = env.ee_target()
        action = obs[keys.STATE].astype(np.float64)
        action[3:] = [np.cos(0.1), 0, 0, np.sin(0.1)]  # 0.2 rad: joint6 would move > 0.05
        _, _, _, _, info = env.step(action)
        assert not info["ik"]["ok"] and info["ik"]["reason"] == "joint_step"
        assert info["action_changed"]["ik_hold"]
        assert np.allclose(env.ee_target(), before)
    finally:
        env.close()


def test_armsim_joint_level_control_and_rendering():
    sim = ArmSim(ArmEnvConfig(image_width_px=64, image_height_px=48))
    try:
        info = sim.reset(seed=1, options={"scene": _scene()})
        assert info["task"].task == "displacement"
        q0 = sim.joint_positions()
        assert q0.shape == (7,) and q0[6] == pytest.approx(sim.config.arm.gripper_rad, abs=1e-3)
        target = q0.copy()
        target[0] += 0.1  # joint1 turns the arm about the base
        target[6] = 0.8
        sim.command_joints(target)
        t0 = sim.time_s
        for _ in range(5):
            sim.step()
        assert sim.time_s - t0 == pytest.approx(5 * sim.control_dt_s)
        q = sim.joint_positions()
        assert np.allclose(q[:6], target[:6], atol=5e-3) and q[6] == pytest.approx(0.8, abs=0.05)
        pos, _ = k.forward(q[:6])
        assert np.allclose(sim.ee_pose()[:3], k.base_to_world(pos, sim.config.arm.base_pos_m), atol=1e-6)
        for cam in ("table", "wrist"):
            img = sim.render(cam)
            assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 1
        with pytest.raises(ValueError, match="outside the limits"):
            sim.command_joints(np.array([0, 0, 3.0, 0, 0, 0, 0.5]))
        with pytest.raises(ValueError, match="7 finite"):
            sim.command_joints(np.full(7, np.nan))
        with pytest.raises(ValueError, match="camera"):
            sim.render("top")
        assert isinstance(sim.evaluate().success, bool)
    finally:
        sim.close()
