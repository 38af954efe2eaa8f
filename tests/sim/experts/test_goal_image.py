"""The goal-image protocol: the expert's final frame in a twin env; the episode env is untouched."""

import numpy as np

from upp import keys
from upp.sim.env import PushEnv
from upp.sim.experts.goal_image import expert_goal_image
from upp.sim.scenes import scene_sampler


def test_goal_image_shows_the_expert_result_and_leaves_the_env_alone():
    env = PushEnv()
    scene = scene_sampler("table1/displacement", split="eval").sample(1)
    obs, info = env.reset(seed=1, options={"scene": scene})
    poses_before = env.object_poses().copy()
    goal = expert_goal_image(env, info)
    assert goal.shape == obs[keys.IMAGE_TABLE].shape and goal.dtype == np.uint8
    np.testing.assert_array_equal(env.object_poses(), poses_before)  # the episode's env did not move
    np.testing.assert_array_equal(env.observe()[keys.IMAGE_TABLE], obs[keys.IMAGE_TABLE])
    # the block moved to the prompted goal: the goal image differs from I0 where the block was / went
    changed = np.abs(goal.astype(int) - obs[keys.IMAGE_TABLE].astype(int)).max(axis=-1) > 40
    assert changed.sum() > 200
    assert np.array_equal(goal, expert_goal_image(env, info))  # deterministic
