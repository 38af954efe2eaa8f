"""The default logger (wandb, offline) through the console entry point.

In a subprocess with a time bound: wandb's offline mode still starts its ``wandb-core`` service, and
once in a fresh-clone CI run (2026-12-25) that service span at 100 % CPU while ``wandb.init`` waited
for it; in-process that hung the whole test run, here it fails this one test with its output.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from tests.conftest import REPO_ROOT


def test_wandb_offline_run_is_written(tmp_path: Path):
    exe = Path(sys.executable).with_name("upp-train")
    run = tmp_path / "run"
    env = {k: v for k, v in os.environ.items() if not k.startswith("WANDB_")}
    env.update(OMP_NUM_THREADS="1", WANDB_SILENT="true")
    try:
        res = subprocess.run(
            [
                str(exe),
                "experiment=tiny",
                "trainer.max_steps=2",
                "trainer.enable_progress_bar=false",
                f"hydra.run.dir={run}",
            ],
            cwd=REPO_ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
    except subprocess.TimeoutExpired as e:
        raise AssertionError(
            f"upp-train with the wandb logger did not end in 300 s:\n{e.stderr!s:.3000}"
        ) from e
    assert res.returncode == 0, f"upp-train failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    runs = list((run / "wandb").glob("offline-run-*"))
    assert len(runs) == 1, f"expected one offline wandb run under {run / 'wandb'}, found {runs}"
    (record,) = runs[0].glob("run-*.wandb")
    assert record.stat().st_size > 0
