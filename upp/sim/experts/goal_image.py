"""The paper's goal-image protocol: the expert first performs the task in a copy of the scene,
its final table image is the goal, and the policy then starts from the original initial state."""

from __future__ import annotations

from typing import Any

import numpy as np

from upp import keys


def expert_goal_image(env: Any, info: dict[str, Any]) -> np.ndarray:
    """Goal image (H, W, 3) uint8 for the episode ``env`` was just reset to.

    Runs the scripted expert on the episode's own prompt in a second PushEnv built from the same
    config and scene (physics only, one render at the end); ``env`` itself is not touched. If the
    expert fails, its last frame is still the goal, as an operator's imperfect demo would be.
    """
    from upp.sim.env import PushEnv
    from upp.sim.experts import make_expert
    from upp.sim.experts.rollout import expert_rng, planar_state

    twin = PushEnv(env.config)
    try:
        _, twin_info = twin.reset(options={"scene": env.scene, "prompt": info["prompt"]})
        task = twin_info["task"]
        expert = make_expert(task.task, twin.config, rng=expert_rng(int(env.scene.seed or 0), task.task))
        ee = twin.ee_pose()
        expert.reset(planar_state(twin, ee, twin_info["object_poses"]), task)
        done = False
        while not done:
            action = expert.act(planar_state(twin, ee, twin_info["object_poses"]))
            ee, _, terminated, truncated, twin_info = twin.step_state(action)
            ee = ee.astype(np.float64)
            done = terminated or truncated
        return twin.observe()[keys.IMAGE_TABLE].copy()
    finally:
        twin.close()
