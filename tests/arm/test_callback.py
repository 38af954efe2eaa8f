"""The OM-Y rollout callback (callbacks=rollout_omy) inside a real (tiny) training run."""

from __future__ import annotations

import math
from pathlib import Path

from tests.hydra_utils import compose_config
from upp.arm.config import ArmEnvConfig
from upp.train import train


def test_omy_rollout_callback_logs_per_task_metrics_and_videos(tmp_path: Path):
    cfg = compose_config(
        "train",
        [
            "experiment=tiny",
            "trainer.enable_progress_bar=false",
            "trainer.max_steps=2",
            "logger=csv",
            "callbacks=rollout_omy",
            "callbacks.rollout_omy.n_envs=1",
            "callbacks.rollout_omy.every_n_epochs=0",
            "callbacks.rollout_omy.env.time_limit_s=0.5",
            "rollout_suite.episodes_per_setting=1",
        ],
        output_dir=tmp_path,
    )
    metrics = train(cfg)
    for row in ("displacement", "grouping", "singulation"):
        assert 0.0 <= metrics[f"rollout_omy/{row}/success_rate"] <= 1.0
        limit = ArmEnvConfig(time_limit_s=0.5).max_ticks_for(row)
        assert 1 <= metrics[f"rollout_omy/{row}/mean_length"] <= limit
    assert math.isfinite(metrics["rollout_omy/displacement/distance_m"])
    assert not any(k.startswith("rollout/") for k in metrics)  # the PushEnv callback is not selected
    videos = sorted((tmp_path / "rollout_omy").rglob("*.mp4"))
    assert len(videos) == 3 and all(v.stat().st_size > 0 for v in videos)
    logged = (tmp_path / "csv").rglob("metrics.csv")
    assert any("rollout_omy/grouping/success_rate" in p.read_text() for p in logged)
