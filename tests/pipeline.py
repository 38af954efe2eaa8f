"""Running upp's console entry points from tests, tiny sizes: collect, train, export, evaluate."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from tests.conftest import REPO_ROOT

SMOKE_EVAL = ("eval/suite@suite=smoke", "suite.episodes_per_setting=1", "n_envs=1", "env.time_limit_s=1.0")
"""One 1-second episode per skill."""


def run_tool(tool: str, *overrides: str, cwd: Path = REPO_ROOT) -> str:
    """Run the console script ``tool`` of this venv; its stdout (a failure shows both streams)."""
    exe = Path(sys.executable).with_name(tool)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "WANDB_MODE": "offline"}
    res = subprocess.run(
        [str(exe), *overrides], cwd=cwd, env=env, capture_output=True, text=True, timeout=600
    )
    assert res.returncode == 0, f"{tool} failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res.stdout


def train(tmp_path: Path, data: Path, *overrides: str) -> Path:
    """``upp-train`` on ``data`` (no workers, CSV logs, 20 % validation); its last checkpoint."""
    run = tmp_path / "train"
    run_tool(
        "upp-train",
        f"data.root={data}",
        "data.num_workers=0",
        f"data.cache_root={tmp_path / 'cache'}",
        "logger=csv",
        f"hydra.run.dir={run}",
        *overrides,
    )
    ckpt = run / "checkpoints" / "last.ckpt"
    assert ckpt.is_file()
    return ckpt


def export(tmp_path: Path, ckpt: Path, name: str = "policy.pt") -> Path:
    """``upp-export`` of ``ckpt`` to ``tmp_path / name``."""
    out = tmp_path / name
    run_tool("upp-export", f"checkpoint={ckpt}", f"output={out}", f"hydra.run.dir={tmp_path / 'x'}")
    return out


def collect_tiny(tmp_path: Path, *overrides: str) -> Path:
    """``upp-collect collect=tiny`` in this process's workers (none); the dataset folder."""
    data = tmp_path / "data"
    run_tool(
        "upp-collect",
        "collect=tiny",
        f"output_dir={data}",
        "workers=0",
        f"hydra.run.dir={tmp_path / 'c'}",
        *overrides,
    )
    assert (data / "meta" / "info.json").is_file()
    return data


def smoke_eval(tmp_path: Path, policy: Path, run: str) -> tuple[dict, str]:
    """``upp-eval`` of ``policy`` on the smoke suite (:data:`SMOKE_EVAL`): its eval JSON and stdout."""
    out = run_tool("upp-eval", f"checkpoint={policy}", *SMOKE_EVAL, f"hydra.run.dir={tmp_path / run}")
    return json.loads((tmp_path / run / "eval_smoke.json").read_text()), out
