"""OM-Y forward kinematics against the rig's facts and against MuJoCo's own kinematics of our model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from upp.arm import kinematics as k
from upp.arm.config import ArmEnvConfig
from upp.arm.model import build_arm_model
from upp.sim.scenes import scene_sampler


def test_push_start_pose_puts_the_ee_at_the_rigs_point_tool_down():
    pos, rot = k.forward(k.Q_PUSH_START)
    assert np.linalg.norm(pos - np.array([0.200, -0.142, 0.008])) < 2e-3
    # The rig: rotation Rz(-7.9 deg) R0, i.e. the tool straight down.
    assert np.allclose(rot, k.tool_down_rotation(np.radians(-7.9)), atol=2e-3)
    assert np.allclose(k.upp_rotation(rot)[:, 2], [0, 0, 1], atol=1e-4)  # upp's EE z is up


def test_ready_pose_matches_the_rig_and_the_zero_pose_stands_upright():
    pos, _ = k.forward(np.array([0, -1.5708, 2.6529, -1.0821, 1.5708, 0]))
    assert np.allclose(pos, [0.191, -0.113, 0.390], atol=2e-3)
    pos, rot = k.forward(np.zeros(6))
    assert np.allclose(pos, [0, -0.1215 + 0.1215 - 0.113 - 0.244, 0.1715 + 0.247 + 0.2195 + 0.1155])
    assert np.allclose(rot, np.eye(3))


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    q = rng.uniform(-2, 2, 6)
    jac, pos, rot = k.jacobian(q)
    eps = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        p2, r2 = k.forward(q + dq)
        assert np.allclose((p2 - pos) / eps, jac[:3, i], atol=1e-5)
        w = r2 @ rot.T  # ~ I + [omega] eps
        assert np.allclose(np.array([w[2, 1], w[0, 2], w[1, 0]]) / eps, jac[3:, i], atol=1e-5)


def test_mujoco_model_agrees_with_the_analytic_kinematics():
    cfg = ArmEnvConfig()
    model, handles, arm = build_arm_model(scene_sampler("table1/displacement", split="eval").sample(0), cfg)
    data = mujoco.MjData(model)
    for q in (k.Q_SIM_HOME, k.Q_PUSH_START, np.array([0.3, -0.5, 1.9, 0.2, -1.0, 0.7])):
        data.qpos[arm.qpos[:6]] = q
        mujoco.mj_forward(model, data)
        pos, rot = k.forward(q)
        assert np.allclose(
            data.xpos[handles.gripper_body], k.base_to_world(pos, cfg.arm.base_pos_m), atol=1e-9
        )
        assert np.allclose(data.xmat[handles.gripper_body].reshape(3, 3), k.upp_rotation(rot), atol=1e-9)


def test_bad_joint_vectors_are_refused_by_name():
    with pytest.raises(ValueError, match="6 finite angles"):
        k.forward(np.array([0, 0, np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="6 finite angles"):
        k.forward(np.zeros(7))
