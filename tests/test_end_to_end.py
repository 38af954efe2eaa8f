"""The whole pipeline through the real console entry points: collect -> train -> eval -> export ->
eval of the export (tiny sizes; about a minute)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from tests.conftest import REPO_ROOT
from upp.sim.config import EnvConfig


def _run(tool: str, *overrides: str, cwd: Path) -> str:
    exe = Path(sys.executable).with_name(tool)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "WANDB_MODE": "offline"}
    res = subprocess.run(
        [str(exe), *overrides], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, f"{tool} failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res.stdout


def test_collect_train_eval_export_eval(tmp_path: Path):
    data = tmp_path / "data"
    _run(
        "upp-collect",
        "collect=tiny",
        f"output_dir={data}",
        "workers=0",
        f"hydra.run.dir={tmp_path / 'c'}",
        cwd=REPO_ROOT,
    )
    assert (data / "meta" / "info.json").is_file()
    run = tmp_path / "train"
    _run(
        "upp-train",
        "experiment=tiny",
        "data=lerobot",
        f"data.root={data}",
        "data.num_workers=0",
        "data.batch_size=8",
        "data.val_fraction=0.2",
        f"data.cache_root={tmp_path / 'cache'}",
        "trainer.max_steps=6",
        "logger=csv",
        f"hydra.run.dir={run}",
        cwd=REPO_ROOT,
    )
    ckpt = run / "checkpoints" / "last.ckpt"
    assert ckpt.is_file()
    common = ["eval/suite@suite=smoke", "suite.episodes_per_setting=1", "n_envs=1", "env.time_limit_s=1.0"]
    out = _run("upp-eval", f"checkpoint={ckpt}", *common, f"hydra.run.dir={tmp_path / 'e1'}", cwd=REPO_ROOT)
    assert "| displacement |" in out
    exported = tmp_path / "policy.pt"
    _run(
        "upp-export",
        f"checkpoint={ckpt}",
        f"output={exported}",
        f"hydra.run.dir={tmp_path / 'x'}",
        cwd=REPO_ROOT,
    )
    _run("upp-eval", f"checkpoint={exported}", *common, f"hydra.run.dir={tmp_path / 'e2'}", cwd=REPO_ROOT)
    eager = json.loads((tmp_path / "e1" / "eval_smoke.json").read_text())
    scripted = json.loads((tmp_path / "e2" / "eval_smoke.json").read_text())
    assert [e["seed"] for e in eager["episodes"]] == [e["seed"] for e in scripted["episodes"]]
    assert [e["prompt"] for e in eager["episodes"]] == [e["prompt"] for e in scripted["episodes"]]
    limit = EnvConfig(time_limit_s=1.0).max_ticks_for  # 1 s at 10 Hz (grouping: x2)
    assert all(1 <= e["length"] <= limit(e["task"]) for e in eager["episodes"] + scripted["episodes"])
