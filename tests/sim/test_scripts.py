"""The simulator's scripts run end to end (tiny sizes): PNG + probe video, and the benchmark JSON."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import av
import cv2

from tests.conftest import REPO_ROOT


def _run_script(*args: str) -> dict[str, Any]:
    """Run `python scripts/...` from the repository root; return the JSON it prints."""
    out = subprocess.run(
        [sys.executable, *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=120, check=True
    )
    return json.loads(out.stdout)


def test_render_scene_writes_png_and_video(tmp_path):
    report = _run_script(
        "scripts/render_scene.py", "--preset", "table1/grouping", "--seed", "1",
        "--out", str(tmp_path / "s.png"), "--video", str(tmp_path / "p.mp4"), "--ticks", "4",
    )  # fmt: skip
    assert report["prompt"]["task"] == "grouping" and report["video_frames"] == 5
    assert cv2.imread(str(tmp_path / "s.png")).shape == (240, 640, 3)
    with av.open(str(tmp_path / "p.mp4")) as c:
        assert sum(1 for _ in c.decode(video=0)) == 5


def test_bench_sim_prints_json():
    report = _run_script(
        "scripts/bench_sim.py", "--ticks", "5", "--resets", "1", "--renders", "5", "--physics-steps", "100"
    )
    for key in ("ticks_per_s", "physics_steps_per_s", "render_pairs_per_s", "reset_s"):
        assert report[key] > 0
    assert report["substeps_per_tick"] == 50 and report["image"] == "320x240"
