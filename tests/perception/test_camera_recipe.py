"""The camera-only recipe end to end at tiny sizes, through its commands: collect, train the
detector, train the object-pose policy on the detector's poses (experiment=cpu_detected), compose
them, evaluate the camera-only policy in the simulator."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.conftest import REPO_ROOT
from tests.pipeline import collect_tiny, smoke_eval, train
from upp import keys
from upp.runtime.loading import load_policy_file


def _script(name: str, *args: str) -> str:
    res = subprocess.run(
        [sys.executable, str(REPO_ROOT / "scripts" / name), *args],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, f"{name} failed:\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}"
    return res.stdout


@pytest.mark.slow
def test_the_camera_only_recipe_runs_from_data_to_evaluation(tmp_path):
    data = collect_tiny(tmp_path, "env.image_height_px=96", "env.image_width_px=128")
    cache = tmp_path / "cache"
    meta = json.loads(
        _script(
            "train_detector.py",
            "--data",
            str(data),
            "--out",
            str(tmp_path / "det.pt"),
            "--steps",
            "20",
            "--batch-size",
            "8",
            "--cache-root",
            str(cache),
            "--eval-frames",
            "50",
            "--val-fraction",
            "0.3",
        )
    )
    assert meta["val"]["objects"] > 0 and meta["steps"] == 20
    ckpt = train(
        tmp_path,
        data,
        "experiment=cpu_detected",
        f"data.env_state_source.detector={tmp_path / 'det.pt'}",
        f"data.cache_root={cache}",
        "trainer.max_steps=4",
        "data.batch_size=4",
        "callbacks=default",
        "data.val_fraction=0.3",
    )
    assert list(cache.rglob("*.detected_*.npy")), "the detections were not cached beside the frames"
    _script(
        "camera_policy.py",
        "--policy",
        str(ckpt),
        "--detector",
        str(tmp_path / "det.pt"),
        "--out",
        str(tmp_path / "cam.ckpt"),
    )
    assert keys.ENV_STATE not in load_policy_file(tmp_path / "cam.ckpt").observation_keys
    result, _ = smoke_eval(tmp_path, tmp_path / "cam.ckpt", "eval")
    assert sorted(e["task"] for e in result["episodes"]) == ["displacement", "grouping", "singulation"]
