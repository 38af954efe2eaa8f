"""scripts/ship_policy.py: the slim checkpoint it cuts loads through the weights-only loader, and a
file over the size limit stops it before anything reaches the shipped folder."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
import torch

from tests.conftest import REPO_ROOT
from upp import weights
from upp.sim.env import ENV_VERSION


def _script():
    spec = importlib.util.spec_from_file_location("ship_policy", REPO_ROOT / "scripts" / "ship_policy.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_slim_checkpoint_holds_the_ema_weights_alone_and_loads(tiny_checkpoint: Path, tmp_path: Path):
    from upp.checkpoint import load_checkpoint_file, load_policy

    ship = _script()
    full = load_checkpoint_file(tiny_checkpoint)
    slim = ship.slim_checkpoint(full, tiny_checkpoint, "0" * 64, "tiny")
    assert "optimizer_states" not in slim and "upp_rng" not in slim and "loops" not in slim
    assert all(k.startswith("ema.module.") for k in slim["state_dict"])
    path = tmp_path / "policy.ckpt"
    torch.save(slim, path)
    policy, _ = load_policy(path)
    reference, _ = load_policy(tiny_checkpoint)
    for a, b in zip(policy.state_dict().values(), reference.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    with pytest.raises(ValueError, match="holds only the EMA weights"):
        load_policy(path, use_ema=False)


def test_a_file_over_the_limit_is_refused_and_nothing_is_shipped(
    tiny_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    summary = {"successes": 1, "episodes": 2, "mean_length": 10.0}
    eval_json = tmp_path / "eval_smoke.json"
    eval_json.write_text(
        json.dumps(
            {
                "suite": "smoke",
                "complete": True,
                "env_version": ENV_VERSION,
                "summary": {"displacement": summary},
                "episodes": [],
            }
        )
    )
    monkeypatch.setattr(weights, "MAX_FILE_BYTES", 1000)
    dest = tmp_path / "weights"
    argv = ["--checkpoint", str(tiny_checkpoint), "--name", "tiny", "--eval-json", str(eval_json)]
    with pytest.raises(SystemExit, match=r"policy\.ckpt is [\d,]+ bytes .* over the 1,000 bytes"):
        _script().main([*argv, "--command", "upp-train experiment=tiny", "--dest", str(dest)])
    assert list(dest.iterdir()) == []  # no shipped folder, no staging left behind
