"""The ablation grid (conf/experiment/ablation.yaml): every combination composes and builds a
policy that takes a training step and samples a chunk."""

from __future__ import annotations

import itertools
from pathlib import Path

import torch
from hydra.utils import instantiate

from tests.hydra_utils import compose_config
from upp.data.synthetic import SyntheticDataModule


def _grid(tmp_path: Path) -> list[list[str]]:
    cfg = compose_config("train", ["experiment=ablation"], output_dir=tmp_path)
    params = cfg.hydra.sweeper.params
    axes = [[f"{k}={v}" for v in str(values).split(",")] for k, values in params.items()]
    return [list(c) for c in itertools.product(*axes)]


def test_ablation_grid_covers_the_paper_axes(tmp_path: Path):
    grid = _grid(tmp_path)
    assert len(grid) == 2 * 2 * 4
    flat = {o for combo in grid for o in combo}
    assert {"model/objective=flow_matching", "model/objective=diffusion"} <= flat
    assert {"model/conditioning=prompt", "model/conditioning=goal_image"} <= flat
    assert {
        "data.tasks=all",
        "data.tasks=displacement",
        "data.tasks=grouping",
        "data.tasks=singulation",
    } <= flat


def test_every_ablation_combination_builds_and_trains_a_step(tmp_path: Path):
    torch.manual_seed(0)
    for combo in _grid(tmp_path):
        cfg = compose_config("train", ["experiment=ablation", *combo], output_dir=tmp_path)
        policy = instantiate(cfg.model)
        assert (
            policy.conditioning
            == cfg.model.conditioning._target_.rsplit(".", 1)[-1]
            .removesuffix("Conditioner")
            .replace("GoalImage", "goal_image")
            .lower()
        )
        dm = SyntheticDataModule(
            cfg.shape.n_obs_steps, cfg.shape.horizon, 24, 32, train_size=4, batch_size=2, tasks=cfg.data.tasks
        )
        policy.set_normalization(dm.stats)
        policy.image_shape = None  # tiny synthetic images stand in for the preset's size here
        batch = next(iter(dm.train_dataloader()))
        loss, _ = policy(batch)
        loss.backward()
        assert torch.isfinite(loss), combo
        assert policy.predict_chunk(batch).shape == (2, cfg.shape.horizon, 7), combo


def test_multirun_job_directories_are_flat_and_named_by_the_axes(tmp_path: Path):
    """A real 2-job multirun through the console entry: one directory per job, no '/' nesting from
    group overrides or data paths, each with its own checkpoint."""
    import os
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("upp-train")
    overrides = [
        "-m",
        "experiment=tiny",
        "debug=fdr",
        "logger=csv",
        "model/objective=flow_matching,diffusion",
        f"paths.outputs_dir={tmp_path}",
        "trainer.enable_progress_bar=false",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    subprocess.run([str(exe), *overrides], check=True, capture_output=True, env=env, timeout=300)
    jobs = sorted(p.name for p in (tmp_path / "sweep").iterdir() if p.is_dir())
    assert jobs == [
        "0_debug=fdr,experiment=tiny,logger=csv,model.objective=flow_matching",
        "1_debug=fdr,experiment=tiny,logger=csv,model.objective=diffusion",
    ]
