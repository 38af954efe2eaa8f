"""The paper's preset stays runnable on CPU: ``experiment=paper`` (ResNet34 at 320x240, the paper's
DiT, flow matching, prompt conditioning) trains a few steps at batch 2 on a collected dataset and
exports to TorchScript, through the real console entry points. Slow: ResNet34 at full resolution."""

from __future__ import annotations

import json

import pytest

from tests.conftest import REPO_ROOT
from tests.test_end_to_end import _run
from upp import keys
from upp.checkpoint import load_policy
from upp.export import load_exported


@pytest.mark.slow
def test_paper_preset_trains_on_cpu_at_batch_2_and_exports(tmp_path):
    data = tmp_path / "data"
    _run(
        "upp-collect",
        "collect=tiny",
        "collect.episodes.grouping=1",
        "collect.episodes.singulation=1",
        f"output_dir={data}",
        "workers=0",
        f"hydra.run.dir={tmp_path / 'c'}",
        cwd=REPO_ROOT,
    )
    run = tmp_path / "train"
    _run(
        "upp-train",
        "experiment=paper",
        f"data.root={data}",
        "data.batch_size=2",
        "data.num_workers=0",
        "data.val_fraction=0.25",
        f"data.cache_root={tmp_path / 'cache'}",
        "trainer=cpu",
        "trainer.max_steps=3",
        "trainer.val_check_interval=3",
        "callbacks=default",
        "logger=csv",
        f"hydra.run.dir={run}",
        cwd=REPO_ROOT,
    )
    ckpt = run / "checkpoints" / "last.ckpt"
    assert ckpt.is_file()
    policy, run_cfg = load_policy(ckpt)
    assert run_cfg["trainer"]["max_steps"] == 3 and run_cfg["task_name"] == "paper"
    # camera-only at run time: both cameras, the EE state and the prompt; no simulator state
    assert set(policy.encoder.input_keys) == {keys.IMAGE_TABLE, keys.IMAGE_WRIST}
    assert keys.ENV_STATE not in policy.normalized_keys()
    assert run_cfg["model"]["encoder"]["backbone"]["arch"] == "resnet34"
    exported = tmp_path / "paper.pt"
    _run(
        "upp-export",
        f"checkpoint={ckpt}",
        f"output={exported}",
        f"hydra.run.dir={tmp_path / 'x'}",
        cwd=REPO_ROOT,
    )
    _, meta = load_exported(exported)
    assert meta, "the export carries its metadata"
    common = ["eval/suite@suite=smoke", "suite.episodes_per_setting=1", "n_envs=1", "env.time_limit_s=1.0"]
    _run("upp-eval", f"checkpoint={exported}", *common, f"hydra.run.dir={tmp_path / 'e'}", cwd=REPO_ROOT)
    result = json.loads((tmp_path / "e" / "eval_smoke.json").read_text())
    assert result["complete"] and len(result["episodes"]) == 3
    assert not any(e.get("failure") == "error" for e in result["episodes"])
