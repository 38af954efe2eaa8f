"""What a rollout callback must have logged after a tiny training run (PushEnv's and the OM-Y's)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

ROWS = ("displacement", "grouping", "singulation")


def assert_rollout_logged(
    metrics: dict[str, Any], run_dir: Path, prefix: str, video_folder: str, env_config: Any
) -> None:
    """Per-task success rates and lengths within the env's time bounds, a finite error, one video
    per row under ``run_dir / video_folder``, and the metrics in the CSV logger's file."""
    for row in ROWS:
        assert 0.0 <= metrics[f"{prefix}/{row}/success_rate"] <= 1.0
        assert 1 <= metrics[f"{prefix}/{row}/mean_length"] <= env_config.max_ticks_for(row)
    assert math.isfinite(metrics[f"{prefix}/displacement/distance_m"])
    videos = sorted((run_dir / video_folder).rglob("*.mp4"))
    assert len(videos) == len(ROWS) and all(v.stat().st_size > 0 for v in videos)
    logged = (run_dir / "csv").rglob("metrics.csv")
    assert any(f"{prefix}/grouping/success_rate" in p.read_text() for p in logged)


def train_tiny_with_rollouts(callback: str, overrides: list[str], output_dir: Path, max_steps: int) -> dict:
    """``upp.train.train`` of ``experiment=tiny`` for ``max_steps`` with the rollout callback group
    ``callback`` (one env, at the end only, one episode per suite row) and ``overrides``."""
    from tests.hydra_utils import compose_config
    from upp.train import train

    cfg = compose_config(
        "train",
        [
            "experiment=tiny",
            "trainer.enable_progress_bar=false",
            f"trainer.max_steps={max_steps}",
            "logger=csv",
            f"callbacks={callback}",
            f"callbacks.{callback}.n_envs=1",
            f"callbacks.{callback}.every_n_epochs=0",
            "rollout_suite.episodes_per_setting=1",
            *overrides,
        ],
        output_dir=output_dir,
    )
    return train(cfg)
