"""The page's worker without a browser: scene resets, refusals that keep the worker going, and a
short run's files (the browser tests cover the page on top of this)."""

from __future__ import annotations

import queue
import re
from pathlib import Path

import pytest

from upp.gui.episode import RunSettings
from upp.gui.headless import scene_prompt
from upp.gui.session import Session, SessionConfig
from upp.runtime.guard import GuardConfig
from upp.sim.config import EnvConfig

pytestmark = pytest.mark.timeout(300)


class Worker:
    """A session on the shipped export with a test's mailbox for what it sends."""

    def __init__(self, out: Path, policy: str = "cpu_x3.pt", phase: str = "ready") -> None:
        self.inbox: queue.Queue = queue.Queue()
        cfg = SessionConfig(policy=policy, run=RunSettings(max_steps=6, speed=0.0), output_dir=str(out))
        self.session = Session(cfg, EnvConfig(), GuardConfig(), lambda m, c: self.inbox.put((m, c)))
        self.session.start()
        self.expect("state", lambda m: m["phase"] == phase, timeout_s=240, errors_ok=phase != "ready")

    def send(self, **msg) -> None:
        self.session.submit(1, msg)

    def expect(
        self, kind: str, test=lambda m: True, timeout_s: float = 60.0, errors_ok: bool = False
    ) -> dict:
        """The next JSON message of ``kind`` that passes ``test`` (frames and others skipped; an
        error on the way fails unless ``errors_ok``)."""
        while True:
            msg, _ = self.inbox.get(timeout=timeout_s)
            if isinstance(msg, dict) and msg["type"] == kind and test(msg):
                return msg
            if isinstance(msg, dict) and msg["type"] == "error" and kind != "error" and not errors_ok:
                raise AssertionError(f"unexpected error: {msg['message']}")


@pytest.fixture(scope="module")
def worker(tmp_path_factory):
    w = Worker(tmp_path_factory.mktemp("session"))
    yield w
    w.session.close()


def test_reset_loads_the_scene_and_bad_values_are_named(worker):
    worker.send(type="reset", preset="table1/singulation", seed=3)
    state = worker.expect("state", lambda m: m["preset"] == "table1/singulation")
    assert state["seed"] == 3 and state["draft"]["points"] == []
    worker.send(type="reset", preset="table7/nothing", seed=0)
    assert "scene preset must be one of" in worker.expect("error")["message"]
    worker.send(type="reset", preset="table1/grouping", seed=-4)
    assert worker.expect("error")["message"] == "seed must be an integer >= 0, got -4"
    worker.send(type="jump")
    assert "unknown message type 'jump'" in worker.expect("error")["message"]
    worker.send(type="stop")
    assert worker.expect("error")["message"] == "no run is active to stop"


def test_refused_runs_name_the_reason_and_the_worker_goes_on(worker):
    worker.send(type="reset", preset="table1/grouping", seed=0)
    worker.expect("state", lambda m: m["preset"] == "table1/grouping")
    worker.send(type="click", x=5.0, y=470.0, display_size=[640, 480])  # bare table
    worker.send(type="click", x=600.0, y=470.0, display_size=[640, 480])
    worker.expect("state", lambda m: len(m["draft"]["points"]) == 2)
    worker.send(type="run")
    assert re.match(
        r"the prompt does not fit the scene: prompt u1=.* shows no object", worker.expect("error")["message"]
    )
    worker.send(type="clear")
    p = scene_prompt("table1/grouping", 0, (128, 96))
    for u in (p.u1, p.u2):
        worker.send(type="click", x=u[0] * 5, y=u[1] * 5, display_size=[640, 480])
    worker.send(type="run", cfg_scale=2.0)
    assert "fixed inside an exported file" in worker.expect("error")["message"]
    worker.send(type="run", t_exec=4)  # T_exec is a rollout setting: fine for an export
    started = worker.expect("started")
    assert started["t_exec"] == 4 and started["prompt"]["task"] == "grouping"
    outcome = worker.expect("outcome")
    assert (
        outcome["length"] == 6
        and outcome["outcome"] == "timeout"
        and outcome["detail"] == "max_steps=6 reached"
    )
    folder = worker.session.out_dir / "episodes" / f"{outcome['run']:03d}"
    assert (folder / "episode.mp4").stat().st_size > 0 and (folder / "dataset.zip").stat().st_size > 0
    assert set(outcome["downloads"]) == {"video", "dataset"}


def test_a_missing_policy_at_start_leaves_a_page_to_load_another(tmp_path):
    w = Worker(tmp_path, policy="/nonexistent/policy.pt", phase="no policy")
    try:
        w.send(type="hello")
        state = w.expect("state")
        assert state["policy"] is None and state["image_size"] == [320, 240]  # the env's own size
        assert "at start: policy file '/nonexistent/policy.pt' does not exist" in w.expect("error")["message"]
        w.send(type="run")
        assert "no policy is loaded" in w.expect("error")["message"]
        w.send(type="policy", policy="cpu_x3.pt")
        state = w.expect("state", lambda m: m["phase"] == "ready", timeout_s=240)
        assert state["policy"]["name"] == "cpu_x3.pt" and state["image_size"] == [128, 96]
    finally:
        w.session.close()
