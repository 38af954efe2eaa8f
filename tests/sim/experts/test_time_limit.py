"""The per-task episode time limit: grouping gets a longer bound than the other skills, as a
factor on ``EnvConfig.time_limit_s`` (so lowering the global limit lowers every task's), enforced
by the env and reported in ``info``."""

from __future__ import annotations

import numpy as np
import pytest
from omegaconf import OmegaConf

from upp.sim.config import GROUPING_TIME_FACTOR, EnvConfig
from upp.sim.env import PushEnv


def test_grouping_gets_its_factor_and_the_other_tasks_the_global_limit():
    cfg = EnvConfig()
    assert cfg.max_ticks_for("displacement") == cfg.max_ticks_for("singulation") == cfg.max_ticks == 300
    assert cfg.max_ticks_for("grouping") == round(300 * GROUPING_TIME_FACTOR)
    assert 45.0 <= cfg.time_limit_for("grouping") <= 60.0
    quick = EnvConfig(time_limit_s=1.0)  # quick tests lower every task's bound
    assert quick.max_ticks_for("grouping") == round(10 * GROUPING_TIME_FACTOR)
    assert EnvConfig(time_factor_by_task={}).max_ticks_for("grouping") == 300
    hydra_like = EnvConfig(time_factor_by_task=OmegaConf.create({"singulation": 1.5}))
    assert hydra_like.max_ticks_for("singulation") == 450 and hydra_like.max_ticks_for("grouping") == 300


@pytest.mark.parametrize(
    ("factors", "match"),
    [
        ({"stacking": 2.0}, "unknown tasks"),
        ({"grouping": 0.0}, "positive number"),
        ({"grouping": float("nan")}, "positive number"),
        ([("grouping", 2.0)], "map task names"),
    ],
)
def test_bad_time_factors_are_refused(factors, match):
    with pytest.raises(ValueError, match=match):
        EnvConfig(time_factor_by_task=factors)
    with pytest.raises(ValueError, match="task must be one of"):
        EnvConfig().time_limit_for("stacking")


def test_env_truncates_at_the_tasks_bound_and_says_so():
    env = PushEnv(EnvConfig(scene="train/grouping", time_limit_s=0.5, image_width_px=64, image_height_px=48))
    try:
        _, info = env.reset(seed=3)
        assert info["task"].task == "grouping"
        limit = round(5 * GROUPING_TIME_FACTOR)
        assert info["max_ticks"] == env.max_ticks == limit
        hold = env.ee_pose()  # the gripper stays put: nothing succeeds, the clock runs out
        for tick in range(1, limit + 1):
            _, _, terminated, truncated, info = env.step_state(hold)
            assert info["max_ticks"] == limit and not terminated
            assert truncated == (tick == limit)
        with pytest.raises(RuntimeError, match="over"):
            env.step_state(hold)
        assert np.isfinite(info["errors"]["pair_distance_m"])
    finally:
        env.close()
