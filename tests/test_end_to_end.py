"""The whole pipeline through the real console entry points: collect -> train -> eval -> export ->
eval of the export (tiny sizes; about a minute)."""

from __future__ import annotations

from pathlib import Path

from tests.pipeline import collect_tiny, export, smoke_eval, train
from upp.sim.config import EnvConfig


def test_collect_train_eval_export_eval(tmp_path: Path):
    data = collect_tiny(tmp_path)
    ckpt = train(
        tmp_path,
        data,
        "experiment=tiny",
        "data=lerobot",
        "data.batch_size=8",
        "data.val_fraction=0.2",
        "trainer.max_steps=6",
    )
    eager, out = smoke_eval(tmp_path, ckpt, "e1")
    assert "| displacement |" in out
    scripted, _ = smoke_eval(tmp_path, export(tmp_path, ckpt), "e2")
    assert [e["seed"] for e in eager["episodes"]] == [e["seed"] for e in scripted["episodes"]]
    assert [e["prompt"] for e in eager["episodes"]] == [e["prompt"] for e in scripted["episodes"]]
    limit = EnvConfig(time_limit_s=1.0).max_ticks_for  # 1 s at 10 Hz (grouping: x2)
    assert all(1 <= e["length"] <= limit(e["task"]) for e in eager["episodes"] + scripted["episodes"])
