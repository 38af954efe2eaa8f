"""``upp.collect.collect.collect`` on the real composed ``collect`` config: a tiny dataset, resumed
without duplicates, extended, and left valid by an interruption (SIGKILL mid-collection)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import REPO_ROOT
from tests.hydra_utils import compose_config
from tests.proc_utils import alive, wait_gone
from upp import keys
from upp.collect.collect import STATE_FILE, collect, skill_plans
from upp.data.atomic import recover
from upp.data.reader import DatasetError, LeRobotReader

# Small images and the fast codec keep this under a minute; the pipeline is the one of the paper preset.
FAST = [
    "collect=tiny",
    "video.codec=h264",
    "progress=false",
    "env.image_width_px=96",
    "env.image_height_px=72",
]


def _cfg(root: Path, *overrides: str):
    return compose_config(
        "collect", [f"output_dir={root}", *FAST, *overrides], output_dir=root.parent / "run"
    )


def _seeds(reader: LeRobotReader) -> list[tuple[str, int]]:
    eps = reader.episodes
    return [(t[0], int(s)) for t, s in zip(eps["tasks"], eps["upp/scene_seed"], strict=True)]


def test_tiny_collection_resume_and_extend(tmp_path: Path):
    root = tmp_path / "ds"
    summary = collect(_cfg(root, "workers=1"))
    assert summary["kept"] == {"displacement": 2, "grouping": 2, "singulation": 2}
    assert summary["root"] == str(root) and summary["size_mb"] > 0

    reader = LeRobotReader(root)
    reader.validate()
    assert reader.task_counts() == {"displacement": 2, "grouping": 2, "singulation": 2}
    seeds = _seeds(reader)
    assert len(set(seeds)) == 6
    cols = reader.read_columns([keys.PROMPT, "episode_index", keys.ACTION, keys.ENV_STATE, keys.STATE])
    for ep in range(6):
        rows = cols["episode_index"] == ep
        prompt = cols[keys.PROMPT][rows]
        assert np.all(prompt == prompt[0])  # one prompt per episode, on every frame
        action, env_state = cols[keys.ACTION][rows], cols[keys.ENV_STATE][rows]
        assert np.allclose(action[:, 2], action[0, 2]) and np.allclose(
            action[:, 4:6], 0.0
        )  # planar, yaw only
        assert np.any(np.abs(np.diff(env_state[:, :12], axis=0)) > 1e-3)  # something was pushed
    info = json.loads((root / "meta/info.json").read_text())
    assert info["features"][keys.IMAGE_TABLE]["shape"] == [72, 96, 3]

    # The same command again: nothing new, nothing duplicated.
    again = collect(_cfg(root, "workers=0"))
    assert again["kept"] == {"displacement": 0, "grouping": 0, "singulation": 0}
    assert _seeds(LeRobotReader(root)) == seeds

    # More episodes of one skill: only the missing one is collected, after the recorded ones.
    more = collect(_cfg(root, "workers=0", "collect.episodes.singulation=3"))
    assert more["kept"]["singulation"] == 1 and sum(more["kept"].values()) == 1
    grown = _seeds(LeRobotReader(root))
    assert grown[:6] == seeds and len(set(grown)) == 7

    # A different expert would mix two distributions into one dataset: refused.
    with pytest.raises(ValueError, match="expert"):
        collect(_cfg(root, "workers=0", "expert.push_speed_m_s=0.05"))


def test_collection_is_independent_of_worker_count(tmp_path: Path):
    one = collect(
        _cfg(tmp_path / "a", "workers=0", "collect.episodes.grouping=0", "collect.episodes.singulation=0")
    )
    two = collect(
        _cfg(tmp_path / "b", "workers=2", "collect.episodes.grouping=0", "collect.episodes.singulation=0")
    )
    assert one["kept"] == two["kept"]
    a, b = LeRobotReader(tmp_path / "a"), LeRobotReader(tmp_path / "b")
    assert _seeds(a) == _seeds(b)
    ca, cb = a.read_columns([keys.ACTION]), b.read_columns([keys.ACTION])
    assert np.array_equal(ca[keys.ACTION], cb[keys.ACTION])


_CHILD = """
import sys
sys.path.insert(0, {repo!r})
from tests.hydra_utils import compose_config
from tests.proc_utils import alive, wait_gone
from upp.collect.collect import collect
from pathlib import Path
root = Path({root!r})
collect(compose_config("collect", [f"output_dir={{root}}", *{fast!r}, "workers=0", "collect.episodes.displacement=6"],
                       output_dir=root.parent / "run"))
"""


def test_killed_collection_leaves_a_valid_dataset_and_resumes(tmp_path: Path):
    root = tmp_path / "ds"
    code = _CHILD.format(repo=str(REPO_ROOT), root=str(root), fast=FAST)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    child = subprocess.Popen([sys.executable, "-c", code], env=env, start_new_session=True)
    info = root / "meta/info.json"
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline:
            if child.poll() is not None:
                pytest.fail(f"the collection finished (rc={child.returncode}) before it could be interrupted")
            if info.exists() and json.loads(info.read_text())["total_episodes"] >= 2:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the collection wrote no episode in time")
    finally:
        os.killpg(child.pid, signal.SIGKILL)  # mid-episode or mid-commit: either must be safe
        child.wait()

    try:
        reader = LeRobotReader(root)
        reader.validate()
    except DatasetError as e:
        # Killed between a commit's journal and its last rename: readers must refuse the dataset
        # (never load it half-applied), and the next writer rolls the commit forward.
        assert "interrupted" in str(e)
        assert recover(root)
        reader = LeRobotReader(root)
        reader.validate()
    partial = _seeds(reader)
    assert len(partial) >= 2 and len(set(partial)) == len(partial)

    summary = collect(_cfg(root, "workers=0", "collect.episodes.displacement=6"))
    final = LeRobotReader(root)
    final.validate()
    assert final.task_counts() == {"displacement": 6, "grouping": 2, "singulation": 2}
    seeds = _seeds(final)
    assert len(set(seeds)) == len(seeds) == 10
    assert seeds[: len(partial)] == partial  # finished episodes were kept as they were
    assert sum(summary["kept"].values()) == 10 - len(partial)
    assert (root / STATE_FILE).exists()


def _workers_of(pid: int) -> list[int]:
    """The pool workers among ``pid``'s children (the resource tracker is not one)."""
    pids = []
    for path in Path(f"/proc/{pid}/task").glob("*/children"):
        for child in path.read_text().split():
            with contextlib.suppress(OSError):
                if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                    pids.append(int(child))
    return pids


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs /proc")
def test_workers_die_with_a_sigkilled_collection(tmp_path: Path):
    """SIGKILL runs no cleanup in the parent: its workers must notice and exit by themselves."""
    root = tmp_path / "ds"
    code = _CHILD.format(repo=str(REPO_ROOT), root=str(root), fast=FAST).replace("workers=0", "workers=2")
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    child = subprocess.Popen([sys.executable, "-c", code], env=env, start_new_session=True)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while len(workers) < 2 and time.monotonic() < deadline and child.poll() is None:
            time.sleep(0.1)
            workers = _workers_of(child.pid)
        assert len(workers) == 2, f"expected 2 workers, found {workers} (rc={child.poll()})"
        time.sleep(3.0)  # into their set-up (or their first episode)
        os.kill(child.pid, signal.SIGKILL)  # the parent alone, not its process group
        child.wait()
        assert wait_gone(workers, 20) == [], "workers outlived their SIGKILLed parent"
    finally:
        for pid in [*workers, child.pid]:
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
        child.wait()


def test_bad_collection_settings_are_refused(tmp_path: Path):
    with pytest.raises(ValueError, match="non-negative"):
        skill_plans(_cfg(tmp_path / "x", "collect.episodes.grouping=-1").collect)
    with pytest.raises(ValueError, match="unknown skill"):
        skill_plans(
            _cfg(tmp_path / "x", "+collect.episodes.stacking=1", "+collect.scenes.stacking=x").collect
        )
    with pytest.raises(ValueError, match="absolute"):
        collect(_cfg(tmp_path / "x", "output_dir=relative/ds"))
    with pytest.raises(ValueError, match="workers"):
        collect(_cfg(tmp_path / "x", "workers=-1"))
