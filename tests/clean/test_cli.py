"""``python -m upp.clean`` end to end: one short episode, its files, and a resumed rerun."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import av
import pytest

from tests.conftest import REPO_ROOT


def _run(out: Path, *overrides: str) -> str:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    res = subprocess.run(
        [sys.executable, "-m", "upp.clean", f"output_dir={out}", f"hydra.run.dir={out}", *overrides],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, f"upp.clean failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res.stdout


def test_a_short_cleaning_run_writes_figures_records_and_a_video(tmp_path: Path) -> None:
    args = (
        "suite.trials=1",
        "suite.only=[oracle_open]",
        "episode.group_max_ticks=3",
        "episode.max_primitives=3",
    )
    stdout = _run(tmp_path, *args)
    assert "| oracle_open |" in stdout and "paper (real robot" in stdout
    result = json.loads((tmp_path / "clean_cleaning.json").read_text())
    s = result["conditions"]["oracle_open"]
    assert s["episodes"] == 1 and 0.0 <= s["completion_rate"] <= 1.0
    assert s["grasps_per_episode"] + s["pushes_per_episode"] <= 3  # the primitive budget
    lines = (tmp_path / "episodes_oracle_open.jsonl").read_text().splitlines()
    header, record = json.loads(lines[0])["header"], json.loads(lines[1])
    assert header["condition"] == "oracle_open" and header["loop"] == "open" and len(header["policy"]) == 64
    assert record["seed"] == 0 and record["plans"][0]["objects"] and len(record["steps"]) <= 3
    md = (tmp_path / "clean_cleaning.md").read_text()
    assert "objects / grasp" in md
    video = tmp_path / "videos" / "oracle_open_seed0.mp4"
    with av.open(str(video)) as c:
        frame = next(c.decode(video=0)).to_ndarray(format="rgb24")
    assert frame.shape == (480, 640, 3)  # the table image at twice its size, plan drawn


def test_the_suite_conditions_are_checked_by_name() -> None:
    from omegaconf import OmegaConf

    from upp.clean.run import _conditions

    suite = OmegaConf.load(REPO_ROOT / "upp" / "conf" / "clean" / "suite" / "cleaning.yaml")
    assert list(_conditions(suite)) == ["oracle_open", "oracle_closed", "vlm_like_closed", "grasp_only"]
    suite.only = ["grasp_only"]
    assert _conditions(suite) == {"grasp_only": {"planner": "oracle", "loop": "closed", "grasp_only": True}}
    suite.only = ["nope"]
    with pytest.raises(ValueError, match=r"unknown conditions \['nope'\]"):
        _conditions(suite)
