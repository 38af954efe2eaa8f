"""upp-export on a real (tiny) checkpoint, and upp-eval of the exported file."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tests.hydra_utils import compose_config
from upp import keys
from upp.checkpoint import load_policy
from upp.eval.run import evaluate
from upp.export import example_batch, export_from_config, exported_chunk_fn, load_exported
from upp.train import train


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("train")
    cfg = compose_config(
        "train",
        ["experiment=tiny", "trainer.max_steps=3", "trainer.enable_progress_bar=false", "logger=csv"],
        output_dir=out,
    )
    return Path(train(cfg)["last_checkpoint"])


def test_export_matches_the_eager_policy(tiny_checkpoint: Path, tmp_path: Path):
    out = tmp_path / "policy.pt"
    cfg = compose_config("export", [f"checkpoint={tiny_checkpoint}", f"output={out}"], output_dir=tmp_path)
    result = export_from_config(cfg)
    assert out.is_file() and result["parity_max_abs_err"] <= 1e-5
    module, meta = load_exported(out)
    policy, _ = load_policy(tiny_checkpoint)
    batch = example_batch(policy, batch_size=3, seed=5)
    noise = torch.randn(3, policy.horizon, keys.ACTION_DIM)
    names = [n for n in meta["inputs"] if n != "noise"]
    got = module(*(batch[n] for n in names), noise)
    torch.testing.assert_close(got, policy.predict_chunk(batch, noise), atol=1e-5, rtol=0)
    chunk = exported_chunk_fn(module, meta)(batch)
    assert chunk.shape == (3, policy.horizon, keys.ACTION_DIM) and torch.isfinite(chunk).all()


def test_upp_eval_runs_an_exported_file(tiny_checkpoint: Path, tmp_path: Path):
    out = tmp_path / "policy.pt"
    export_from_config(
        compose_config("export", [f"checkpoint={tiny_checkpoint}", f"output={out}"], output_dir=tmp_path)
    )
    cfg = compose_config(
        "eval",
        [
            f"checkpoint={out}",
            "eval/suite@suite=smoke",
            "suite.episodes_per_setting=1",
            "n_envs=1",
            "env.time_limit_s=0.5",
            "videos_per_setting=0",
        ],
        output_dir=tmp_path / "eval",
    )
    result = evaluate(cfg)
    assert set(result["summary"]) == {"displacement", "grouping", "singulation"}
    assert all(r["length"] <= 5 for r in result["episodes"])
    assert (tmp_path / "eval" / "eval_smoke.json").is_file() and (
        tmp_path / "eval" / "eval_smoke.md"
    ).is_file()
