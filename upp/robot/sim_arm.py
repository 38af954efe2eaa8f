"""The simulated OM-Y as the rosbridge server's robot: the arm env at joint level, and its judge.

:class:`SimArm` holds an :class:`upp.arm.sim.ArmSim` (the MuJoCo OM-Y at joint level over an
``ArmPushEnv``: PushEnv's scenes, cameras, prompts and goal predicates) reset on one scene, and offers what
:class:`~upp.robot.sim_server.SimOmy` drives: measured joints, joint targets, one physics step, the
two cameras, the objects' poses. It also knows what a real rig cannot: the scene's own prompt
(:meth:`SimArm.scene_prompt`, as PushEnv samples it), the task a given prompt resolves to with the
simulator's oracles, and whether the objects satisfy it (:meth:`SimArm.evaluate`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from upp.prompt import Prompt
from upp.sim.predicates import GoalResult, evaluate_goal
from upp.sim.prompts import resolve_prompt
from upp.sim.spec import TaskSpec


@dataclass(frozen=True)
class SimArmConfig:
    """The simulated scene (``robot.server`` keys of ``conf/robot/sim.yaml``).

    Args:
        scene: a scene preset of the simulator (``upp.sim.scenes.preset_names()``).
        seed: the scene's seed in the preset's evaluation stream (``scene_split``).
        scene_split: ``eval`` (the evaluation scenes) or ``train``.
        image_width_px, image_height_px: the rendered camera size.
    """

    scene: str = "table1/displacement"
    seed: int = 0
    scene_split: str = "eval"
    image_width_px: int = 320
    image_height_px: int = 240


class SimArm:
    """:class:`~upp.robot.sim_server.SimRobot` over the arm env (module docstring)."""

    def __init__(self, config: SimArmConfig) -> None:
        from upp.arm.config import ArmEnvConfig
        from upp.arm.sim import ArmSim

        self.config = config
        env_cfg = ArmEnvConfig(
            scene=config.scene,
            scene_split=config.scene_split,
            image_width_px=int(config.image_width_px),
            image_height_px=int(config.image_height_px),
        )
        self.arm = ArmSim(env_cfg)
        self.arm.reset(seed=int(config.seed))
        self.env = self.arm.env  # the judge's view: I0's segmentation, the table camera, the objects
        self.physics_dt_s = float(env_cfg.physics_dt_s)
        self.base_pos_m = tuple(float(v) for v in env_cfg.arm.base_pos_m)
        self._task: TaskSpec = self.env.task
        self._initial = self.evaluate()

    # ------------------------------------------------------------------------------ the robot
    def joint_positions(self) -> np.ndarray:
        return self.arm.joint_positions()

    def command_joints(self, joints: np.ndarray) -> None:
        self.arm.command_joints(joints)

    def step(self) -> None:
        self.arm.step(1)

    def render(self, camera: str) -> np.ndarray:
        return self.arm.render(camera)

    def object_poses(self) -> np.ndarray:
        return self.env.object_poses()

    def ee_pose(self) -> np.ndarray:
        return self.arm.ee_pose()

    def close(self) -> None:
        self.arm.close()

    # ------------------------------------------------------------------------------ the judge
    def scene_prompt(self) -> Prompt:
        """The prompt PushEnv samples for this scene (pixels of the rendered table image)."""
        return self.env.prompt

    def set_prompt(self, prompt: Prompt) -> TaskSpec:
        """Judge the episode on the task ``prompt`` resolves to (the simulator's oracles on I0);
        ValueError if u1 points at no object."""
        size = (int(self.config.image_width_px), int(self.config.image_height_px))
        self._task = resolve_prompt(
            prompt.resized(size), self.env.initial_segmentation, self.env.table_camera
        )
        self._initial = self.evaluate()
        return self._task

    def evaluate(self) -> GoalResult:
        """The task's goal predicate on the objects now."""
        return evaluate_goal(self._task, self.env.object_state(), self.env.config.thresholds)

    def goal_error_m(self, result: GoalResult | None = None) -> float:
        """How far the task is from done (m, 0 when its distance test holds): the source's distance
        to the goal point (displacement) or to the target (grouping), or how much clearance the
        source lacks (singulation: ``singulation_r_m`` minus its centre clearance)."""
        e = (result if result is not None else self.evaluate()).errors
        if self._task.task == "displacement":
            return float(e["distance_m"])
        if self._task.task == "grouping":
            return float(e["pair_distance_m"])
        return max(float(self.env.config.thresholds.singulation_r_m) - float(e["clearance_m"]), 0.0)

    def progress(self) -> str:
        result = self.evaluate()
        return f"sim {self._task.task}: error {self.goal_error_m(result):.3f} m, success {result.success}"

    def summary(self) -> dict[str, Any]:
        """The episode's verdict: success, failure, continuous errors now and at the start."""
        result = self.evaluate()
        return {
            "scene": self.config.scene,
            "seed": int(self.config.seed),
            "task": self._task.task,
            "success": bool(result.success),
            "failure": bool(result.failure),
            "errors": {k: float(v) for k, v in result.errors.items()},
            "initial_errors": {k: float(v) for k, v in self._initial.errors.items()},
            "goal_error_m": self.goal_error_m(result),
            "initial_goal_error_m": self.goal_error_m(self._initial),
        }
