"""``train()`` on the real composed config with ``data=lerobot``, on a dataset written by LeRobot."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.data.conftest import LEROBOT_FIXTURE, set_stored_value
from tests.hydra_utils import compose_config
from upp import keys
from upp.data.reader import DatasetError, LeRobotReader
from upp.data.windows import split_episodes
from upp.lit import PolicyModule
from upp.train import train

VAL_FRACTION = 0.3  # of the fixture's 4 episodes, seed 0: episode 0 (file-000) validates, 1-3 train


def _config(tmp_path: Path, root: Path):
    return compose_config(
        "train",
        [
            "experiment=tiny",
            "trainer.enable_progress_bar=false",
            "debug=fdr",
            "data=lerobot",
            f"data.root={root}",
            f"data.cache_root={tmp_path / 'cache'}",
            "data.num_workers=0",
            "data.batch_size=4",
            f"data.val_fraction={VAL_FRACTION}",
        ],
        output_dir=tmp_path,
    )


def test_train_runs_on_a_lerobot_dataset(tmp_path):
    metrics = train(_config(tmp_path, LEROBOT_FIXTURE))
    assert metrics["global_step"] == 1
    assert math.isfinite(metrics["train/loss"]) and math.isfinite(metrics["val/loss"])


@pytest.mark.parametrize(
    ("split", "episode", "relpath"),
    [("val", 0, "data/chunk-000/file-000.parquet"), ("train", 3, "data/chunk-000/file-001.parquet")],
)
def test_a_nan_in_an_episode_is_refused_before_the_first_step(tmp_path, monkeypatch, split, episode, relpath):
    """The dataset check runs on every root before training: the error names the file, the episode
    and the frame (not NaN normalization statistics, nor a NaN val/loss with a "best" checkpoint)."""
    root = Path(shutil.copytree(LEROBOT_FIXTURE, tmp_path / "ds"))
    splits = split_episodes(np.arange(4), LeRobotReader(root).episode_tasks(), VAL_FRACTION, seed=0)
    assert episode in dict(zip(("train", "val"), splits, strict=True))[split]
    assert set_stored_value(root, keys.ACTION, episode=episode, frame=2, value=math.nan).as_posix() == relpath

    def no_step(*args, **kwargs):
        raise AssertionError("a training step ran on a dataset holding a NaN")

    monkeypatch.setattr(PolicyModule, "training_step", no_step)
    with pytest.raises(DatasetError) as err:
        train(_config(tmp_path, root))
    assert err.value.path == root / relpath
    assert "column 'action' holds non-finite values in 1 of " in err.value.problem
    assert f"episode {episode} frame 2 (action[0] = nan)" in err.value.problem


def test_a_nan_in_an_extra_root_is_refused(tmp_path):
    extra = Path(shutil.copytree(LEROBOT_FIXTURE, tmp_path / "extra"))
    set_stored_value(extra, keys.STATE, episode=1, frame=0, value=math.inf, component=6)
    cfg = _config(tmp_path, LEROBOT_FIXTURE)
    cfg.data.extra_roots = [str(extra)]
    with pytest.raises(DatasetError, match=r"episode 1 frame 0 \(observation.state\[6\] = inf\)") as err:
        train(cfg)
    assert err.value.path == extra / "data/chunk-000/file-000.parquet"
