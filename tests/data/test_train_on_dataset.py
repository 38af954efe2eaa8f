"""``train()`` on the real composed config with ``data=lerobot``, on a dataset written by LeRobot."""

from __future__ import annotations

import math

from tests.data.conftest import LEROBOT_FIXTURE
from tests.hydra_utils import compose_config
from upp.train import train


def test_train_runs_on_a_lerobot_dataset(tmp_path):
    cfg = compose_config(
        "train",
        [
            "experiment=tiny",
            "trainer.enable_progress_bar=false",
            "debug=fdr",
            "data=lerobot",
            f"data.root={LEROBOT_FIXTURE}",
            f"data.cache_root={tmp_path / 'cache'}",
            "data.num_workers=0",
            "data.batch_size=4",
            "data.val_fraction=0.3",
        ],
        output_dir=tmp_path,
    )
    metrics = train(cfg)
    assert metrics["global_step"] == 1
    assert math.isfinite(metrics["train/loss"]) and math.isfinite(metrics["val/loss"])
