"""The rollout callback inside a real (tiny) training run."""

from __future__ import annotations

from pathlib import Path

from tests.eval.rollout_checks import assert_rollout_logged, train_tiny_with_rollouts
from upp.sim.config import EnvConfig


def test_rollout_callback_logs_success_and_video(tmp_path: Path):
    metrics = train_tiny_with_rollouts("rollout", ["env.time_limit_s=1.0"], tmp_path, max_steps=4)
    # 1 s at 10 Hz (grouping: x2)
    assert_rollout_logged(metrics, tmp_path, "rollout", "rollouts", EnvConfig(time_limit_s=1.0))
