"""``upp-deploy`` as a user runs it (``python -m upp.robot.deploy``): the shipped policy through the
real roslibpy client against the simulated OM-Y, recorded as a dataset upp's reader accepts."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from tests.conftest import REPO_ROOT
from tests.robot.conftest import OMY, SCENE, SEED, make_sim, trajectories
from upp.data.reader import LeRobotReader


def deploy_cmd(tmp_path: Path, *overrides: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "upp.robot.deploy",
        "checkpoint=cpu_x3",
        f"paths.outputs_dir={tmp_path}",
        f"hydra.run.dir={tmp_path}/run",
        "record.image_height_px=96",
        "record.image_width_px=128",
        "video.codec=h264",
        "progress_every=5",
        *overrides,
    ]


def env() -> dict[str, str]:
    return {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONUNBUFFERED": "1"}


def episode_row(root: Path) -> pd.Series:
    reader = LeRobotReader(root)
    reader.validate(decode=True)
    files = sorted((root / "meta" / "episodes").rglob("*.parquet"))
    return pd.concat([pd.read_parquet(f) for f in files]).iloc[-1]


def prompt_overrides(prompt) -> list[str]:
    return [
        f"prompt.task={prompt.task}",
        f"prompt.u1=[{prompt.u1[0]},{prompt.u1[1]}]",
        f"prompt.u2=[{prompt.u2[0]},{prompt.u2[1]}]",
        f"prompt.image_size=[{prompt.image_size[0]},{prompt.image_size[1]}]",
    ]


@pytest.mark.parametrize("sig", [signal.SIGINT, pytest.param(signal.SIGTERM, marks=pytest.mark.slow)])
def test_a_signal_holds_the_arm_and_closes_a_valid_dataset(tmp_path, sig):
    with make_sim() as sim:
        prompt = sim.call(lambda: sim.sim.robot.scene_prompt())
        base = ",".join(str(v) for v in sim.call(lambda: sim.sim.robot.base_pos_m))
        cmd = deploy_cmd(
            tmp_path,
            "robot=omy",
            f"robot.url={sim.url}",
            f"robot.object_poses_topic={OMY.object_poses_topic}",
            f"robot.base_pos_m=[{base}]",
            "max_ticks=1000",
            *prompt_overrides(prompt),
        )
        proc = subprocess.Popen(
            cmd, cwd=REPO_ROOT, env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("deploy: tick 11/"):
                break
        assert proc.poll() is None, "".join(lines[-30:])
        before = len(trajectories(sim))
        t_signal = time.monotonic()
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=60)
        after = sim.server.received_on(OMY.trajectory_topic)
    log = "".join(lines) + out
    assert proc.returncode == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], log[-3000:]
    assert "received: holding the arm" in log
    # the hold: the last command sent again after the signal
    assert len(after) > before and after[-1].t_s > t_signal
    sent = trajectories(sim)
    np.testing.assert_array_equal(sent[-1], sent[-2])
    row = episode_row(tmp_path / "datasets" / "deploy")
    assert row["upp/outcome"] == "interrupted" and row["length"] >= 11
    summary = json.loads((tmp_path / "run" / "deploy_summary.json").read_text())
    assert summary["outcome"] == "interrupted" and summary["ticks"] == row["length"]


def test_the_shipped_policy_pushes_on_the_simulated_omy(tmp_path):
    """robot=sim: the server in the deploy process, the scene's own prompt; the simulation judges.
    ``deploy(cfg)`` in this process (the config composed as upp-deploy composes it) saves the
    interpreter start; the client and server are the real ones all the same."""
    from tests.hydra_utils import compose_config
    from upp.robot.deploy import deploy

    overrides = deploy_cmd(
        tmp_path,
        "robot=sim",
        f"robot.server.scene={SCENE}",
        f"robot.server.seed={SEED}",
        "robot.server.image_width_px=160",
        "robot.server.image_height_px=120",
        "prompt.task=scene",
        "max_ticks=60",
        "safety.max_image_age_s=1.0",
        "safety.max_joint_age_s=1.0",
        "safety.max_object_age_s=1.0",
    )[3:]  # generous watchdog bounds: a loaded 2-core machine delays the simulated OM-Y's messages
    summary = deploy(compose_config("deploy", overrides, output_dir=tmp_path / "run"))
    sim = summary["sim"]
    print(json.dumps({k: summary[k] for k in ("outcome", "ticks", "safety", "sim")}, indent=1))
    assert summary["exit_code"] == 0 and summary["backend"]["sent"] >= 0.5 * summary["ticks"]
    assert sim["goal_error_m"] < sim["initial_goal_error_m"]  # the block moved toward the prompted goal
    row = episode_row(tmp_path / "datasets" / "deploy")
    assert row["tasks"][0] == "displacement" and row["length"] == summary["ticks"]
    assert row["upp/outcome"] == summary["outcome"]
