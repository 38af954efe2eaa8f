"""The paper's goal-image protocol: the expert first performs the task in a copy of the scene,
its final table image is the goal, and the policy then starts from the original initial state."""

from __future__ import annotations

from typing import Any

import numpy as np

from upp import keys


def expert_goal_image(env: Any, info: dict[str, Any]) -> np.ndarray:
    """Goal image (H, W, 3) uint8 for the episode ``env`` was just reset to.

    Runs the scripted expert for the episode's prompt in a second PushEnv built from the same
    config and scene (physics only, one render at the end); ``env`` itself is not touched.
    If the expert fails, its last frame is still the goal, as an operator's imperfect demo would be.
    """
    from upp.sim.env import PushEnv
    from upp.sim.experts import make_expert

    twin = PushEnv(env.config)
    try:
        twin.reset(options={"scene": env.scene, "prompt": info["prompt"]})
        expert = make_expert(twin, seed=int(env.scene.seed or 0))
        done = False
        while not done:
            _, _, terminated, truncated, _ = twin.step_state(expert.act(twin))
            done = terminated or truncated
        return twin.observe()[keys.IMAGE_TABLE].copy()
    finally:
        twin.close()
