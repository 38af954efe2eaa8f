"""The OM-Y rollout callback (callbacks=rollout_omy): its config, and a real (tiny) training run."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra.utils import instantiate

from tests.eval.rollout_checks import assert_rollout_logged, train_tiny_with_rollouts
from tests.hydra_utils import compose_config
from upp.arm.config import ArmEnvConfig
from upp.eval.callback import RolloutCallback


def test_rollout_omy_config_builds_a_rollout_callback_on_the_arm_env():
    cfg = compose_config("train", ["experiment=tiny", "callbacks=rollout_omy", "env.time_limit_s=3.0"])
    callback = instantiate(cfg.callbacks.rollout_omy)
    assert isinstance(callback, RolloutCallback) and callback.prefix == "rollout_omy"
    assert isinstance(callback.env, ArmEnvConfig) and callback.suite["name"] == "smoke"
    assert "rollout" not in cfg.callbacks  # the PushEnv rollouts are another option of the group


@pytest.mark.slow
def test_omy_rollout_callback_logs_per_task_metrics_and_videos(tmp_path: Path):
    overrides = ["callbacks.rollout_omy.env.time_limit_s=0.5"]
    metrics = train_tiny_with_rollouts("rollout_omy", overrides, tmp_path, max_steps=2)
    assert_rollout_logged(metrics, tmp_path, "rollout_omy", "rollout_omy", ArmEnvConfig(time_limit_s=0.5))
    assert not any(k.startswith("rollout/") for k in metrics)  # the PushEnv callback is not selected
