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
