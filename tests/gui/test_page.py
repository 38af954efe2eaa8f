"""The prompt page end to end: ``python -m upp.gui`` on a free port, a real headless Chromium
clicking on it, the shipped policy cpu_x3 pushing in the simulator.

One server and one browser serve the module (starting them is most of the cost); each test
leaves the page ready for the next, and the last one stops the server with Ctrl-C.
"""

from __future__ import annotations

import asyncio
import io
import itertools
import json
import os
import re
import signal
import time
import urllib.request
import zipfile
from pathlib import Path

import aiohttp
import av
import cv2
import numpy as np
import pytest

from upp import keys
from upp.data.reader import LeRobotReader
from upp.gui.headless import Page, chromium, scene_prompt, server_url, spawn_server
from upp.prompt import Prompt
from upp.viz import draw_prompt

PRESET, SEED = "table1/grouping", 0
POLICY_SIZE = (128, 96)  # the image size of the shipped cpu_x3 (its export loads in a second)
PAGE_SIZE = (640, 480)
MAX_STEPS = 30

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """(server process, page URL, server log, the page): the browser starts while the server does."""
    tmp = tmp_path_factory.mktemp("gui")
    log = tmp / "server.log"
    args = [
        f"output_dir={tmp}/out",
        f"hydra.run.dir={tmp}/hydra",
        f"preset={PRESET}",
        f"seed={SEED}",
        f"run.max_steps={MAX_STEPS}",
        "policy=cpu_x3.pt",
    ]
    proc = spawn_server(args, log)
    driver = None
    try:
        try:
            driver = chromium(tmp / "chromium-profile")
        except FileNotFoundError as err:  # no Chromium here: CI sets UPP_REQUIRE_BROWSER=1 and installs it
            if os.environ.get("UPP_REQUIRE_BROWSER") == "1":
                raise
            pytest.skip(str(err))
        url = server_url(proc, log)
        page = Page(driver, url)
        page.wait_ready()
        yield proc, url, log, page
    finally:
        if driver is not None:
            driver.quit()
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="module")
def prompt() -> Prompt:
    """A grouping prompt on the scene's two objects (the env's own human-like sampler, on I0)."""
    p = scene_prompt(PRESET, SEED, POLICY_SIZE)
    assert p.task == "grouping"
    return p


def _said(page: Page, log: Path, pattern: str) -> None:
    """``pattern`` shows as an error in the page's message line and in the server log."""
    page.wait(lambda: re.search(pattern, page.text("message")), 30, f"message {pattern!r}")
    assert page.element("message").get_attribute("class") == "error"
    logged = r"WARNING\] - client \d+: " + pattern
    page.wait(lambda: re.search(logged, log.read_text()), 10, f"log line {logged!r}")


def _page_is_up(url: str) -> None:
    with urllib.request.urlopen(url, timeout=10) as r:
        assert r.status == 200 and b"prompt page" in r.read()


def _decode(png: bytes) -> np.ndarray:
    return cv2.cvtColor(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _settled(page: Page) -> None:
    """Wait until no frame arrived for half a second (the stills of the last commands are in)."""
    last = [page.frames(), time.monotonic()]

    def quiet() -> bool:
        n = page.frames()
        if n != last[0]:
            last[:] = [n, time.monotonic()]
        return time.monotonic() - last[1] > 0.5

    page.wait(quiet, 30, "the page to settle")


def _click_and_get_still(page: Page, x: float, y: float) -> np.ndarray:
    n = page.frames()
    page.click_image(x, y)
    page.wait(lambda: page.frames() > n, 10, "the still image after the click")
    return _decode(page.table_image())


def test_bad_input_gets_a_message_on_the_page_and_in_the_log(session):
    proc, url, log, page = session
    page.wait(lambda: page.frames() >= 1, 30, "the scene's table image")
    page.press("run")
    _said(page, log, r"run needs a prompt: click u1 \(the object to push\), u2 \(the object to push it to\)")
    page.click_image(-8, 100)  # on the frame around the image
    _said(page, log, r"click outside the table image: u1=\(-[\d.]+, [\d.]+\) lies outside the 640x480 image")
    page.element("policy-path").send_keys("/nonexistent/policy.ckpt")
    page.press("load-policy")
    _said(page, log, r"policy file '/nonexistent/policy.ckpt' does not exist")
    page.element("policy-path").clear()
    assert page.text("policy-info").startswith("cpu_x3.pt: prompt")  # the loaded policy stays
    assert proc.poll() is None
    _page_is_up(url)
    page.wait_ready(5)


def test_another_site_cannot_open_the_websocket(session):
    proc, url, log, _ = session

    async def connect(origin: str) -> int:
        async with aiohttp.ClientSession() as http:
            try:
                async with http.ws_connect(f"{url}ws", headers={"Origin": origin}) as ws:
                    await ws.close()
                    return 101
            except aiohttp.WSServerHandshakeError as err:
                return err.status

    assert asyncio.run(connect("http://evil.example")) == 403
    assert asyncio.run(connect(url.rstrip("/"))) == 101  # the page's own origin
    assert "refused a websocket from origin http://evil.example" in log.read_text()
    assert proc.poll() is None


def test_grouping_prompt_run_in_a_real_browser(session, prompt, tmp_path):
    proc, url, log, page = session
    page.press("clear")
    page.press("task-grouping")
    page.wait(lambda: page.element("task-grouping").is_selected(), 5, "grouping selected")
    page.driver.execute_script(  # the test's own record of where the clicks landed
        "window.clicks = []; document.getElementById('stage').addEventListener('click', (e) => {"
        "const r = document.getElementById('table').getBoundingClientRect();"
        "window.clicks.push([e.clientX - r.left, e.clientY - r.top]); }, true);"
    )
    _settled(page)
    clean = _decode(page.table_image())
    assert clean.shape == (PAGE_SIZE[1], PAGE_SIZE[0], 3)
    scale = PAGE_SIZE[0] / POLICY_SIZE[0]
    _click_and_get_still(page, prompt.u1[0] * scale, prompt.u1[1] * scale)
    still = _click_and_get_still(page, prompt.u2[0] * scale, prompt.u2[1] * scale)
    c1, c2 = (tuple(map(float, c)) for c in page.driver.execute_script("return window.clicks"))
    assert np.allclose([c1, c2], np.array([prompt.u1, prompt.u2]) * scale, atol=1.0)
    on_page = Prompt("grouping", c1, c2, PAGE_SIZE)
    assert np.array_equal(still, draw_prompt(clean, on_page)), "the page must show upp.viz's drawing"
    expected = on_page.resized(POLICY_SIZE)  # what the env must get

    page.press("run")
    page.wait(lambda: page.data("env-prompt", "prompt"), 30, "the run to start")
    got = json.loads(page.data("env-prompt", "prompt"))
    assert (got["task"], tuple(got["u1"]), tuple(got["u2"]), tuple(got["image_size"])) == (
        "grouping",
        expected.u1,
        expected.u2,
        POLICY_SIZE,
    )
    assert f"grouping prompt u1={expected.u1} u2={expected.u2} on the 128x96 policy image" in log.read_text()

    samples = []  # (frames, tick, pair distance) while the policy runs
    while not page.data("outcome", "outcome") and len(samples) < 200:
        distance = page.driver.execute_script(
            "const r = document.querySelector('#errors tr[data-key=pair_distance_m]');"
            "return r ? Number(r.dataset.value) : null;"
        )
        samples.append((page.frames(), int(page.data("tick", "tick") or -1), distance))
        time.sleep(0.25)
    page.wait(lambda: page.data("outcome", "outcome"), 60, "the outcome")
    frames = [s[0] for s in samples]
    ticks = [s[1] for s in samples if s[1] >= 0]
    distances = {s[2] for s in samples if s[2] is not None}
    assert len(samples) >= 4 and all(b >= a for a, b in itertools.pairwise(frames))
    assert sum(b > a for a, b in itertools.pairwise(frames)) >= 3, f"frames stalled: {frames}"
    assert len(set(ticks)) >= 3 and len(distances) >= 2, f"the predicate panel did not update: {samples}"
    outcome = page.data("outcome", "outcome")
    assert outcome in ("success", "failure", "timeout"), outcome
    tick = int(page.data("tick", "tick"))
    assert tick == MAX_STEPS or outcome != "timeout"
    print(f"page frame rate while the policy ran: {page.text('run-fps')}")
    shot = tmp_path / "prompt_page.png"
    page.driver.save_screenshot(str(shot))
    assert cv2.imread(str(shot)).shape[0] > 400

    # Downloads: the page's video and the episode as a LeRobot-v3 dataset with the prompt.
    run = int(re.search(r"/episodes/(\d+)/video", page.element("dl-video").get_attribute("href")).group(1))
    with (
        urllib.request.urlopen(f"{url}episodes/{run}/video", timeout=30) as r,
        av.open(io.BytesIO(r.read())) as v,
    ):
        n_video = sum(1 for _ in v.decode(video=0))
    assert n_video == tick + 1  # the first observation, then one frame per tick
    with urllib.request.urlopen(f"{url}episodes/{run}/dataset", timeout=30) as r:
        zipfile.ZipFile(io.BytesIO(r.read())).extractall(tmp_path)
    reader = LeRobotReader(tmp_path / "dataset")
    reader.validate(decode=True)
    assert reader.num_episodes == 1 and reader.num_frames == tick and reader.episode_tasks() == ["grouping"]
    prompt_px = reader.read_columns([keys.PROMPT])[keys.PROMPT]
    assert np.array_equal(prompt_px, np.broadcast_to(np.float32([*expected.u1, *expected.u2]), (tick, 4)))
    assert reader.info["features"][keys.PROMPT]["info"] == {"image_width_px": 128, "image_height_px": 96}
    assert proc.poll() is None


def test_a_second_page_watches_a_run_and_ctrl_c_stops_the_server(session, prompt):
    proc, url, log, page = session
    page.element("max-steps").clear()
    page.element("max-steps").send_keys("2000")
    page.press("clear")
    page.click_prompt(prompt)
    page.press("run")
    page.wait(lambda: page.text("phase") == "running", 30, "the run to start")
    page.press("pause")  # still active: the run holds the simulator while paused
    page.wait(lambda: page.text("phase") == "paused", 30, "the run to pause")
    first = page.driver.current_window_handle
    page.driver.switch_to.new_window("tab")
    try:
        second = Page(page.driver, url)
        notice = r"a run started by another page \(client \d+\) is in progress: this page watches it"
        second.wait(lambda: re.search(notice, second.text("message")), 30, "the watching notice")
        second.wait(lambda: second.frames() >= 1, 30, "the run's frame on the watching page")
        assert second.element("run").get_attribute("disabled") is not None
        second.click_image(100, 100)
        _said(second, log, notice)
    finally:
        page.driver.close()
        page.driver.switch_to.window(first)
    assert page.text("phase") == "paused" and proc.poll() is None
    page.press("pause")  # resume
    n = page.frames()
    page.wait(lambda: page.frames() > n + 2, 30, "frames after resuming")

    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    rc = proc.wait(timeout=30)
    print(f"upp-gui exited {rc} {time.monotonic() - t0:.1f} s after SIGINT during a run")
    assert rc == 0
    text = log.read_text()
    assert re.search(r"run \d+ ended: stopped", text) and text.rstrip().endswith("stopped")
