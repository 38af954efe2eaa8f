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


def _json_lines(*args: str) -> list[dict[str, Any]]:
    out = subprocess.run(
        [sys.executable, *args], cwd=REPO_ROOT, capture_output=True, text=True, timeout=300, check=True
    )
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def test_plot_trajectories_of_the_expert_and_of_a_policy(tmp_path, tiny_checkpoint):
    from upp.sim.config import EnvConfig
    from upp.sim.env import PushEnv
    from upp.sim.experts.rollout import run_expert_episode
    from upp.sim.scenes import scene_sampler

    expert = _json_lines(
        "scripts/plot_trajectories.py", "expert", "--setting", "table1/displacement", "--seeds", "0",
        "--out", str(tmp_path / "expert"),
    )  # fmt: skip
    # The plotted episode is the expert's on the evaluation scene of that seed.
    env = PushEnv(EnvConfig(image_height_px=96, image_width_px=128))
    scene = scene_sampler("table1/displacement", split="eval").sample(0)  # as upp-eval draws it
    ep = run_expert_episode(env, 0, scene=scene, record=False)
    assert expert == [{"seed": 0, "success": ep.success, "length": ep.length, "errors": ep.errors}]
    plot = cv2.imread(str(tmp_path / "expert" / "table1_displacement_0.png"))
    assert plot is not None and plot.shape[2] == 3
    assert (plot != 235).any(axis=2).mean() > 0.005  # paths, outlines, rings and title were drawn

    policy = _json_lines(
        "scripts/plot_trajectories.py", str(tiny_checkpoint), "--setting", "table1/grouping", "--seeds", "1", "2",
        "--out", str(tmp_path / "policy"),
    )  # fmt: skip
    assert [r["seed"] for r in policy] == [1, 2] and all(r["length"] >= 1 for r in policy)
    sheet = cv2.imread(str(tmp_path / "policy" / "table1_grouping_sheet.png"))
    single = cv2.imread(str(tmp_path / "policy" / "table1_grouping_1.png"))
    assert sheet.shape[0] == single.shape[0] and sheet.shape[1] == 2 * single.shape[1]
