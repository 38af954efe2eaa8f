"""The paper's preset stays runnable on CPU: ``experiment=paper`` (ResNet34 at 320x240, the paper's
DiT, flow matching, prompt conditioning) trains a few steps at batch 2 on a collected dataset and
exports to TorchScript, through the real console entry points. Slow: ResNet34 at full resolution."""

from __future__ import annotations

import pytest

from tests.pipeline import collect_tiny, export, smoke_eval, train
from upp import keys
from upp.checkpoint import load_policy
from upp.export import load_exported


@pytest.mark.slow
def test_paper_preset_trains_on_cpu_at_batch_2_and_exports(tmp_path):
    data = collect_tiny(tmp_path, "collect.episodes.grouping=1", "collect.episodes.singulation=1")
    ckpt = train(
        tmp_path,
        data,
        "experiment=paper",
        "data.batch_size=2",
        "data.val_fraction=0.25",
        "trainer=cpu",
        "trainer.max_steps=3",
        "trainer.val_check_interval=3",
        "callbacks=default",
    )
    policy, run_cfg = load_policy(ckpt)
    assert run_cfg["trainer"]["max_steps"] == 3 and run_cfg["task_name"] == "paper"
    # camera-only at run time: both cameras, the EE state and the prompt; no simulator state
    assert set(policy.encoder.input_keys) == {keys.IMAGE_TABLE, keys.IMAGE_WRIST}
    assert keys.ENV_STATE not in policy.normalized_keys()
    assert run_cfg["model"]["encoder"]["backbone"]["arch"] == "resnet34"
    exported = export(tmp_path, ckpt, "paper.pt")
    _, meta = load_exported(exported)
    assert meta, "the export carries its metadata"
    result, _ = smoke_eval(tmp_path, exported, "e")
    assert result["complete"] and len(result["episodes"]) == 3
    assert not any(e.get("failure") == "error" for e in result["episodes"])
