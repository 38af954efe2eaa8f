"""The rollout callback inside a real (tiny) training run."""

from __future__ import annotations

import math
from pathlib import Path

from tests.hydra_utils import compose_config
from upp.sim.config import EnvConfig
from upp.train import train


def test_rollout_callback_logs_success_and_video(tmp_path: Path):
    cfg = compose_config(
        "train",
        [
            "experiment=tiny",
            "trainer.enable_progress_bar=false",
            "trainer.max_steps=4",
            "logger=csv",
            "callbacks=rollout",
            "callbacks.rollout.n_envs=1",
            "callbacks.rollout.every_n_epochs=0",
            "rollout_suite.episodes_per_setting=1",
            "env.time_limit_s=1.0",
        ],
        output_dir=tmp_path,
    )
    metrics = train(cfg)
    for row in ("displacement", "grouping", "singulation"):
        assert 0.0 <= metrics[f"rollout/{row}/success_rate"] <= 1.0
        limit = EnvConfig(time_limit_s=1.0).max_ticks_for(row)  # 1 s at 10 Hz (grouping: x2)
        assert 1 <= metrics[f"rollout/{row}/mean_length"] <= limit
    assert math.isfinite(metrics["rollout/displacement/distance_m"])
    videos = sorted((tmp_path / "rollouts").rglob("*.mp4"))
    assert len(videos) == 3 and all(v.stat().st_size > 0 for v in videos)
    logged = (tmp_path / "csv").rglob("metrics.csv")
    assert any("rollout/grouping/success_rate" in p.read_text() for p in logged)
