"""Evaluations that survive failure: an episode that raises is recorded, not fatal; a policy that
emits NaN is held by the motion guard; Ctrl-C keeps what finished; the same command resumes; an
episode's result does not depend on n_envs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.hydra_utils import compose_config
from tests.proc_utils import default_sigint
from upp.eval.run import evaluate


def _overrides(ckpt: Path, *extra: str) -> list[str]:
    return [
        f"checkpoint={ckpt}",
        "eval/suite@suite=smoke",
        "env.time_limit_s=0.5",
        "videos_per_setting=0",
        *extra,
    ]


def _run(ckpt: Path, out: Path, *extra: str) -> dict:
    return evaluate(compose_config("eval", _overrides(ckpt, *extra), output_dir=out))


def _outcomes(result: dict) -> list[tuple]:
    return [(r["setting"], r["seed"], r["length"], r["success"], r["errors"]) for r in result["episodes"]]


def test_an_episode_that_raises_is_recorded_and_the_suite_goes_on(
    tiny_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    from upp.sim.env import PushEnv

    reset = PushEnv.reset

    def failing_reset(self, *, seed=None, options=None):
        if seed == 1:
            raise ValueError("prompt pixel u2=(-3.0, 5.0) is outside the 64x48 image")
        return reset(self, seed=seed, options=options)

    monkeypatch.setattr(PushEnv, "reset", failing_reset)
    result = _run(tiny_checkpoint, tmp_path, "n_envs=1")  # one slot: the env runs in this process
    failed = [r for r in result["episodes"] if r["failure"] == "error"]
    assert len(result["episodes"]) == 6 and result["complete"]
    assert [r["seed"] for r in failed] == [1, 1, 1]
    assert all("outside the 64x48 image" in r["error"] and not r["success"] for r in failed)
    assert all(s["errored"] == 1 for s in result["summary"].values())
    assert "(1 errored)" in (tmp_path / "eval_smoke.md").read_text()


def test_a_policy_emitting_nan_or_far_poses_is_held_by_the_guard(
    tiny_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
):
    import upp.eval.run as run
    from tests.runtime.wild import record_env_commands, wild_loader

    monkeypatch.setattr(run, "load_policy_file", wild_loader(run.load_policy_file))
    sent = record_env_commands(monkeypatch)
    result = _run(tiny_checkpoint, tmp_path, "n_envs=1", "suite.episodes_per_setting=1")
    assert sent and all(np.isfinite(a).all() for a in sent)
    box = result["guard"]["config"]
    assert all(
        box["workspace_x_m"][0] <= a[0] <= box["workspace_x_m"][1] and a[2] <= box["z_m"][1] for a in sent
    )
    counts = result["guard"]["counts"]
    assert (
        counts["ticks"] == len(sent) and counts["rejected_nonfinite"] > 0 and counts["clipped_workspace"] > 0
    )
    assert all(r["failure"] != "error" and r["guard"]["rejected_nonfinite"] > 0 for r in result["episodes"])


def test_results_do_not_depend_on_n_envs(tiny_checkpoint: Path, tmp_path: Path):
    one = _run(tiny_checkpoint, tmp_path / "one", "n_envs=1")
    two = _run(tiny_checkpoint, tmp_path / "two", "n_envs=2")
    assert _outcomes(one) == _outcomes(two)


def test_ctrl_c_keeps_the_finished_episodes_and_the_same_command_resumes(
    tiny_checkpoint: Path, tmp_path: Path
):
    out = tmp_path / "eval"
    # 24 episodes of up to 8 s: on a quiet fast machine the 6 short ones of the smoke suite all
    # finished in the moment between the first record and the interrupt (a complete run).
    n = 24
    run = ("n_envs=2", "env.time_limit_s=8.0", f"suite.episodes_per_setting={n // 3}")
    cmd = [
        sys.executable,
        "-c",
        "from upp.cli import eval_main; eval_main()",
        *_overrides(tiny_checkpoint, *run),
        f"hydra.run.dir={out}",
    ]
    env = {**os.environ, "MUJOCO_GL": "egl", "WANDB_MODE": "offline"}
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, preexec_fn=default_sigint
    )
    records = out / "episodes_smoke.jsonl"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if records.is_file() and len(records.read_text().splitlines()) >= 2:  # header + 1 episode
            break
        time.sleep(0.2)
    assert proc.poll() is None, f"evaluation ended before it could be interrupted:\n{proc.stderr.read()}"
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stderr, stderr
    partial = json.loads((out / "eval_smoke.json").read_text())
    kept = len(partial["episodes"])
    assert not partial["complete"] and 1 <= kept < n
    # The same command on the same directory runs only the missing episodes ...
    resumed = _run(tiny_checkpoint, out, *run)
    assert resumed["complete"] and len(resumed["episodes"]) == n
    assert len(records.read_text().splitlines()) == 1 + n
    # ... to the results an uninterrupted run gives.
    fresh = _run(tiny_checkpoint, tmp_path / "fresh", *run)
    assert _outcomes(resumed) == _outcomes(fresh)


def test_resume_refuses_another_evaluation_in_the_same_directory(tiny_checkpoint: Path, tmp_path: Path):
    _run(tiny_checkpoint, tmp_path, "n_envs=1", "suite.episodes_per_setting=1")
    with pytest.raises(ValueError, match="noise_seed"):
        _run(tiny_checkpoint, tmp_path, "n_envs=1", "suite.episodes_per_setting=1", "noise_seed=5")


def test_resume_refuses_other_env_settings_in_the_same_directory(tiny_checkpoint: Path, tmp_path: Path):
    _run(tiny_checkpoint, tmp_path, "n_envs=1", "suite.episodes_per_setting=1")
    with pytest.raises(ValueError, match="'env'"):
        _run(tiny_checkpoint, tmp_path, "n_envs=1", "suite.episodes_per_setting=1", "env.time_limit_s=0.7")
