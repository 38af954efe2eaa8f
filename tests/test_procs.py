"""upp.procs: workers die with their parent (even a SIGKILLed one), oversubscription is logged."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.conftest import REPO_ROOT
from tests.hydra_utils import compose_config
from tests.proc_utils import alive, wait_gone
from upp import procs

# The child starts a grandchild that calls die_with_parent(child) and then sleeps; the child
# prints the grandchild's pid and sleeps until it is killed.
_CHILD = """
import subprocess, sys, time
grandchild = subprocess.Popen([sys.executable, "-c", {grandchild!r}])
print(grandchild.pid, flush=True)
time.sleep(120)
"""
_GRANDCHILD = """
import os, sys, time
sys.path.insert(0, {repo!r})
from upp import procs
if {fallback_only!r}:
    procs._started_by_main_thread = lambda pid: False  # the polling thread alone
procs.die_with_parent(os.getppid(), poll_s=0.1)
time.sleep(120)
"""


def _kill_all(pids: list[int]) -> None:
    for pid in pids:
        if alive(pid):
            os.kill(pid, signal.SIGKILL)


pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


@pytest.mark.parametrize("fallback_only", [False, True], ids=["pdeathsig", "polling"])
def test_worker_dies_with_its_sigkilled_parent(fallback_only: bool):
    grandchild = _GRANDCHILD.format(repo=str(REPO_ROOT), fallback_only=fallback_only)
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD.format(grandchild=grandchild)], stdout=subprocess.PIPE, text=True
    )
    worker = int(child.stdout.readline())
    try:
        time.sleep(1.0)  # the grandchild is set up (or still starting: then it finds its parent gone)
        assert alive(worker)
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
        assert wait_gone([worker], 10) == []
    finally:
        _kill_all([worker, child.pid])
        child.wait()


def test_worker_whose_parent_is_already_gone_exits():
    code = f"import sys; sys.path.insert(0, {str(REPO_ROOT)!r}); from upp import procs; procs.die_with_parent(-1)"
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == procs.ORPHAN_EXIT_CODE


def test_worker_started_from_a_thread_outlives_that_thread():
    """PR_SET_PDEATHSIG fires when the parent *thread* ends: not set for a child of another thread."""
    grandchild = _GRANDCHILD.format(repo=str(REPO_ROOT), fallback_only=False).replace(
        "time.sleep(120)", "print('ready', flush=True); time.sleep(2); print('alive', flush=True)"
    )
    started: list[subprocess.Popen] = []

    def start() -> None:  # returns (the thread ends) once the worker is set up
        started.append(
            subprocess.Popen([sys.executable, "-c", grandchild], stdout=subprocess.PIPE, text=True)
        )
        assert started[0].stdout.readline().strip() == "ready"

    thread = threading.Thread(target=start)
    thread.start()
    thread.join()
    try:
        out, _ = started[0].communicate(timeout=60)
        assert started[0].returncode == 0 and out.strip() == "alive"
    finally:
        _kill_all([started[0].pid])


# ---------------------------------------------------------------------- oversubscription


def test_oversubscription_warning(monkeypatch, caplog):
    monkeypatch.setattr(procs, "available_cores", lambda: 4)
    with caplog.at_level(logging.WARNING, logger="upp.procs"):
        assert not procs.warn_oversubscription("workers", 4)
        assert not procs.warn_oversubscription("n_envs", 3, extra=1)
        assert caplog.records == []
        assert procs.warn_oversubscription("n_envs", 8, extra=1)
    (record,) = caplog.records
    assert record.levelno == logging.WARNING
    message = record.getMessage()
    assert "n_envs=8 runs 9 busy processes on 4 cores" in message and "set n_envs <= 3" in message
    assert "1/2.2" in message  # the expected slowdown of each process


def test_available_cores_is_the_affinity():
    expected = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert procs.available_cores() == expected >= 1


def test_collect_and_evaluate_warn(monkeypatch, caplog, tmp_path: Path):
    from upp.collect.collect import collect
    from upp.eval.run import evaluate

    monkeypatch.setattr(procs, "available_cores", lambda: 2)
    with caplog.at_level(logging.WARNING, logger="upp.procs"):
        # (both stop right after the check: a bad setting, a missing checkpoint)
        cfg = compose_config(
            "collect", [f"output_dir={tmp_path / 'ds'}", "workers=3", "max_attempts_factor=0.5"], tmp_path
        )
        with pytest.raises(ValueError, match="max_attempts_factor"):
            collect(cfg)
        cfg = compose_config("eval", [f"checkpoint={tmp_path / 'none.ckpt'}", "n_envs=3"], tmp_path)
        with pytest.raises(FileNotFoundError):
            evaluate(cfg)
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == 2
    assert messages[0].startswith("workers=3 runs 3 busy processes on 2 cores")
    assert messages[1].startswith("n_envs=3 runs 3 busy processes on 2 cores")
