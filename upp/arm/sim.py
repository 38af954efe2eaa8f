"""``ArmSim``: the simulated OM-Y at the joint level, for a robot server behind the ROS protocol.

The robot of the real rig takes joint targets and reports joint states and camera images; this
is the same in simulation: upp's table, objects and cameras with the OM-Y (an
``upp.arm.env.ArmPushEnv`` underneath, so scenes, prompts and success predicates are PushEnv's),
driven by :meth:`command_joints` + :meth:`step` instead of EE-pose actions. Time runs only in
:meth:`step` (``time_s`` is the physics clock, for message timestamps).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from upp.arm.config import ArmEnvConfig
from upp.arm.env import ArmPushEnv
from upp.sim.predicates import GoalResult

CAMERAS: tuple[str, ...] = ("table", "wrist")
"""Camera names of :meth:`ArmSim.render` (the rig's ``camera_scene1`` and ``camera_wrist``)."""


class ArmSim:
    """The OM-Y in upp's pushing scene, commanded by joint targets (see the module docstring).

    Args:
        config: the arm env's config (image size, scenes, the arm's base pose and actuators).
    """

    def __init__(self, config: ArmEnvConfig | None = None) -> None:
        self.env = ArmPushEnv(config if config is not None else ArmEnvConfig())
        self.config = self.env.config

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Start an episode as ``PushEnv.reset`` (same ``seed`` and ``options``: scene, prompt,
        prompt_kind); the arm stands at the scene's EE start. Returns PushEnv's reset info
        (prompt, task, object poses, ...)."""
        _, info = self.env.reset(seed=seed, options=options)
        return info

    @property
    def time_s(self) -> float:
        """Simulated time since the episode's model was built (s)."""
        return float(self.env.data.time)

    @property
    def control_dt_s(self) -> float:
        """One control tick (s): ``1 / config.control_hz``."""
        return 1.0 / self.config.control_hz

    def joint_positions(self) -> np.ndarray:
        """Measured joints (7,) rad: ``joint1..joint6``, ``rh_r1_joint`` (``upp.arm.kinematics.JOINT_NAMES``)."""
        return self.env.joint_positions()

    def joint_velocities(self) -> np.ndarray:
        """Measured joint velocities (7,) rad/s."""
        return self.env.joint_velocities()

    def command_joints(self, q7: np.ndarray) -> None:
        """Position-actuator targets (7,) rad, reached linearly over the next :meth:`step`."""
        self.env.command_joints(q7)

    def step(self, n_substeps: int | None = None) -> None:
        """Advance ``n_substeps`` physics steps (``config.physics_dt_s`` each; default one control tick)."""
        self.env.advance(n_substeps)

    def render(self, camera_name: str) -> np.ndarray:
        """(H, W, 3) uint8 image of ``"table"`` or ``"wrist"``."""
        return self.env.render_camera(camera_name)

    def ee_pose(self) -> np.ndarray:
        """Measured EE pose (7,) [x, y, z, qw, qx, qy, qz] in the world frame (upp's EE frame)."""
        return self.env.ee_pose()

    def evaluate(self) -> GoalResult:
        """The episode's goal predicate on the current state."""
        return self.env.evaluate()

    def close(self) -> None:
        self.env.close()
