"""``ArmPushEnv``: PushEnv with the OM-Y arm instead of the floating gripper.

Same observation and action spaces, scenes, prompts, predicates, rewards and time bounds as
``upp.sim.env.PushEnv`` (it *is* a PushEnv; only the model and the tracking differ), so every
policy trained in PushEnv runs here unchanged. Each tick the commanded EE pose goes through
PushEnv's projection (planar, workspace, step limits), then IK (``upp.arm.ik``, seeded with the
current joint command, per-tick joint-step limit) to joint targets, which the position actuators
track while the targets move linearly over the tick's physics steps (as a 1-point joint
trajectory would). When IK fails the arm holds its last command (the EE target stays where it
was) and ``info["ik"]`` says so; ``info["action_changed"]["ik_hold"]`` counts it beside the
other interventions. The observed EE pose is the measured one (the arm lags its target a little).

Beyond PushEnv: :meth:`joint_positions`, :meth:`command_joints`, :meth:`advance` (joint-level
control, for a simulated robot behind the ROS protocol, see ``upp.arm.sim.ArmSim``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from upp.arm import ik
from upp.arm.config import ArmEnvConfig
from upp.arm.kinematics import (
    GRIPPER_RANGE_RAD,
    JOINT_LOWER_RAD,
    JOINT_UPPER_RAD,
    Q_PUSH_START,
    base_to_world,
    forward,
    world_to_base,
)
from upp.arm.model import ArmHandles, build_arm_model
from upp.sim.env import PushEnv
from upp.sim.geometry import wrap_angle
from upp.sim.scene import SceneHandles
from upp.sim.spec import SceneSpec

ARM_ENV_VERSION = 1
"""Bump when the arm's semantics change (model, actuators, IK, base pose)."""
ARM_ENV_ID = f"upp/ArmPush-v{ARM_ENV_VERSION}"


class ArmPushEnv(PushEnv):
    """Prompted planar pushing with the simulated OM-Y (see the module docstring)."""

    def __init__(self, config: ArmEnvConfig | None = None, render_mode: str | None = None) -> None:
        config = config if config is not None else ArmEnvConfig()
        if not isinstance(config, ArmEnvConfig):
            raise ValueError(f"ArmPushEnv needs an ArmEnvConfig, got {type(config).__name__}")
        super().__init__(config, render_mode)
        self._arm: ArmHandles | None = None
        self._q_cmd = np.zeros(7)  # joint command (6 arm + gripper), rad
        self._last_ik: ik.IKResult | None = None

    # ------------------------------------------------------------------------ PushEnv's seams
    def _build_model(self, scene: SceneSpec) -> tuple[mujoco.MjModel, SceneHandles]:
        model, handles, self._arm = build_arm_model(scene, self.config)
        return model, handles

    def _init_effector(self) -> None:
        """Joints for the scene's EE start (IK from the home pose, else from the rig's push start);
        a start the arm cannot reach is an error naming it."""
        x, y, yaw = self._target
        arm = self.config.arm
        target = world_to_base([x, y, self.config.ee_height_m], arm.base_pos_m)
        for seed in (np.array(arm.home_q_rad), Q_PUSH_START):
            res = ik.solve(target, yaw, seed, arm.ik, max_joint_step_rad=None)
            if res.ok:
                break
        else:
            raise ValueError(
                f"the arm cannot reach the scene's EE start ({x:.3f}, {y:.3f}) m, yaw {yaw:.3f} rad "
                f"(IK: {res.reason}, {res.pos_err_m * 1e3:.1f} mm, {np.degrees(res.rot_err_rad):.2f} deg)"
            )
        self._q_cmd = np.array([*res.q, arm.gripper_rad])
        self._last_ik = res
        self._data.qpos[self._arm.qpos] = self._q_cmd
        self._data.ctrl[self._arm.actuator] = self._q_cmd

    def _track(self, target: np.ndarray) -> None:
        """IK to the tick's target (hold on failure), then joint targets moved linearly over the tick."""
        arm = self.config.arm
        goal = world_to_base([target[0], target[1], self.config.ee_height_m], arm.base_pos_m)
        res = ik.solve(goal, float(target[2]), self._q_cmd[:6], arm.ik)
        self._last_ik = res
        new = np.array([*res.q, self._q_cmd[6]])
        if res.ok:
            self._target = np.array([target[0], target[1], wrap_angle(target[2])])
        self._move_joints(new, self.config.substeps)

    def step_state(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """PushEnv's tick, its ``info`` with the tick's IK outcome under ``"ik"``."""
        pose, reward, terminated, truncated, info = super().step_state(action)
        res = self._last_ik
        info["ik"] = {
            "ok": res.ok,
            "reason": res.reason,
            "pos_err_m": res.pos_err_m,
            "rot_err_rad": res.rot_err_rad,
            "iters": res.iters,
        }
        info["action_changed"]["ik_hold"] = not res.ok
        return pose, reward, terminated, truncated, info

    # ----------------------------------------------------------------------------- joint level
    def _move_joints(self, q7: np.ndarray, n_substeps: int) -> None:
        """Move the joint targets linearly to ``q7`` over ``n_substeps`` physics steps, with the
        segment's velocity fed forward (``ArmHandles.lead_s``)."""
        m, d, arm = self._model, self._data, self._arm
        start = self._q_cmd.copy()
        lead = arm.lead_s * (q7 - start) / (n_substeps * m.opt.timestep)  # (7,) rad
        for k in range(1, n_substeps + 1):
            d.ctrl[arm.actuator] = start + (k / n_substeps) * (q7 - start) + lead
            mujoco.mj_step(m, d)
        d.ctrl[arm.actuator] = q7  # at rest until the next command
        self._q_cmd = q7.copy()

    def joint_positions(self) -> np.ndarray:
        """Measured joints (7,) float64 rad: ``joint1..joint6``, ``rh_r1_joint``."""
        self._require_scene()
        return self._data.qpos[self._arm.qpos].copy()

    def joint_velocities(self) -> np.ndarray:
        """Measured joint velocities (7,) float64 rad/s."""
        self._require_scene()
        return self._data.qvel[self._arm.dof].copy()

    def joint_command(self) -> np.ndarray:
        """The position actuators' current targets (7,) float64 rad."""
        self._require_scene()
        return self._q_cmd.copy()

    def command_joints(self, q7: np.ndarray) -> None:
        """Set the joint targets (7,) rad (6 arm + gripper) for the next :meth:`advance`; ValueError for
        a wrong shape, a non-finite value or a value outside the joint limits."""
        self._require_scene()
        q = np.asarray(q7, dtype=np.float64)
        lower = np.array([*JOINT_LOWER_RAD, GRIPPER_RANGE_RAD[0]])
        upper = np.array([*JOINT_UPPER_RAD, GRIPPER_RANGE_RAD[1]])
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"joint command must be 7 finite angles (rad), got {q7!r}")
        bad = np.flatnonzero((q < lower) | (q > upper))
        if bad.size:
            raise ValueError(
                f"joint command {q.tolist()} is outside the limits at joints {bad.tolist()} "
                f"(lower {lower.tolist()}, upper {upper.tolist()})"
            )
        self._pending = q

    def advance(self, n_substeps: int | None = None) -> None:
        """Run ``n_substeps`` physics steps (default one control tick) towards the last
        :meth:`command_joints` targets (reached linearly over the steps), no rendering. The
        episode's tick counter and time bound are PushEnv's ``step`` business, not this one's."""
        self._require_scene()
        n = self.config.substeps if n_substeps is None else int(n_substeps)
        if n < 1:
            raise ValueError(f"n_substeps must be a positive integer, got {n_substeps!r}")
        target = getattr(self, "_pending", None)
        self._move_joints(self._q_cmd if target is None else target, n)
        self._pending = None
        self._target = self._commanded_xy_yaw()

    def _commanded_xy_yaw(self) -> np.ndarray:
        """(x, y, yaw) in the world of the joint command's EE pose (PushEnv's target after joint moves)."""
        pos, rot = forward(self._q_cmd[:6])
        world = base_to_world(pos, self.config.arm.base_pos_m)
        return np.array([world[0], world[1], np.arctan2(rot[1, 2], rot[0, 2])])  # EE z: world +x at yaw 0

    def render_camera(self, camera: str) -> np.ndarray:
        """(H, W, 3) uint8 image of camera ``"table"`` or ``"wrist"`` now."""
        self._require_scene()
        ids = {"table": self._handles.table_camera, "wrist": self._handles.wrist_camera}
        if camera not in ids:
            raise ValueError(f"camera must be one of {list(ids)}, got {camera!r}")
        return self._renderer.rgb(self._data, ids[camera])


if ARM_ENV_ID not in gym.registry:
    gym.register(id=ARM_ENV_ID, entry_point="upp.arm.env:ArmPushEnv")
