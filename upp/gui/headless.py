"""A headless Chromium driven by Selenium, and the page and server helpers around it: what the
page's tests, its frame-rate benchmark and its screenshot use (needs Debian's ``chromium`` and
``chromium-driver`` and the ``selenium`` package; nothing here runs in the server).

The flags keep Chromium off the network (this machine has none, and without them it stalls
trying): no QUIC, no background networking, no component updates, no sync, a fresh profile.
"""

from __future__ import annotations

import base64
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

CHROMIUM_FLAGS: tuple[str, ...] = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
CHROMIUM_CANDIDATES = ("/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome")
DRIVER_CANDIDATES = ("/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver")


def _find(env: str, candidates: tuple[str, ...], what: str) -> str:
    for path in (os.environ.get(env), *candidates):
        if path and Path(path).is_file() and os.access(path, os.X_OK):
            return path
    found = shutil.which(Path(candidates[0]).name)
    if found:
        return found
    raise FileNotFoundError(
        f"no {what} found (tried ${env} and {list(candidates)}); on Debian: "
        "apt-get install -y chromium chromium-driver"
    )


def chromium(user_data_dir: str | os.PathLike[str], window: tuple[int, int] = (1500, 1000)) -> Any:
    """A Selenium ``webdriver.Chrome`` on a headless Chromium with a fresh profile in ``user_data_dir``.

    ``$UPP_CHROMIUM`` / ``$UPP_CHROMEDRIVER`` point at other binaries."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = _find("UPP_CHROMIUM", CHROMIUM_CANDIDATES, "Chromium")
    for flag in (
        *CHROMIUM_FLAGS,
        f"--user-data-dir={user_data_dir}",
        f"--window-size={window[0]},{window[1]}",
    ):
        options.add_argument(flag)
    service = Service(executable_path=_find("UPP_CHROMEDRIVER", DRIVER_CANDIDATES, "chromedriver"))
    return webdriver.Chrome(service=service, options=options)


def spawn_server(args: list[str], log_path: Path) -> subprocess.Popen:
    """Start ``python -m upp.gui port=0 <args>`` with its output in ``log_path`` (see :func:`server_url`)."""
    with open(log_path, "wb") as log:  # the child keeps its own descriptor
        return subprocess.Popen(
            [sys.executable, "-m", "upp.gui", "port=0", *args], stdout=log, stderr=subprocess.STDOUT
        )


def server_url(proc: subprocess.Popen, log_path: Path, timeout_s: float = 180.0) -> str:
    """The page's URL once the server says where it serves; RuntimeError with the log (and the
    server killed) when it exits or says nothing in ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        match = re.search(r"upp-gui: serving on (http://\S+)", log_path.read_text(errors="replace"))
        if match:
            return match.group(1)
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    proc.kill()
    proc.wait()
    raise RuntimeError(
        f"upp-gui did not start (exit {proc.returncode}):\n{log_path.read_text(errors='replace')}"
    )


class Page:
    """The prompt page in a Selenium driver: waits, clicks in displayed-image pixels, readouts."""

    def __init__(self, driver: Any, url: str) -> None:
        self.driver, self.url = driver, url
        driver.get(url)

    def element(self, element_id: str) -> Any:
        from selenium.webdriver.common.by import By

        return self.driver.find_element(By.ID, element_id)

    def text(self, element_id: str) -> str:
        return self.element(element_id).text

    def data(self, element_id: str, name: str) -> str:
        return self.element(element_id).get_attribute(f"data-{name}") or ""

    def wait(self, predicate: Any, timeout_s: float = 60.0, what: str = "the page") -> Any:
        """Poll ``predicate()`` until it is truthy; TimeoutError naming ``what`` otherwise."""
        deadline = time.monotonic() + timeout_s
        while True:
            value = predicate()
            if value:
                return value
            if time.monotonic() > deadline:
                raise TimeoutError(f"waited {timeout_s:.0f} s for {what}; message: {self.text('message')!r}")
            time.sleep(0.05)

    def wait_ready(self, timeout_s: float = 120.0) -> None:
        self.wait(lambda: self.text("phase") == "ready", timeout_s, "phase 'ready'")

    def frames(self) -> int:
        return int(self.data("frames", "count") or 0)

    def click_image(self, x: float, y: float) -> None:
        """Click at displayed-image pixel (x, y) of the table image ((0, 0) its top-left corner;
        WebDriver moves by whole CSS pixels from the element's centre, so the click lands within
        a pixel of it; outside the image it lands on the frame around it)."""
        from selenium.webdriver.common.action_chains import ActionChains

        img = self.element("table")
        w, h = img.size["width"], img.size["height"]
        target = self.element("stage") if not (0 <= x <= w and 0 <= y <= h) else img
        rect, base = target.rect, img.rect
        dx = base["x"] + x - (rect["x"] + rect["width"] / 2)
        dy = base["y"] + y - (rect["y"] + rect["height"] / 2)
        ActionChains(self.driver).move_to_element_with_offset(target, round(dx), round(dy)).click().perform()

    def click_prompt(self, prompt: Any) -> None:
        """Click ``prompt``'s u1 then u2, scaled from its image to the page's table image."""
        from upp.prompt import resize_pixel

        size = (
            int(self.element("table").get_attribute("width")),
            int(self.element("table").get_attribute("height")),
        )
        for u in (prompt.u1, prompt.u2):
            n = self.frames()
            self.click_image(*resize_pixel(u, prompt.image_size, size))
            self.wait(lambda n=n: self.frames() > n, 30, "the still image after a click")

    def press(self, element_id: str) -> None:
        self.element(element_id).click()

    def table_image(self) -> bytes:
        """The bytes of the table image the page shows now (PNG while a prompt is clicked)."""
        script = (
            "const done = arguments[arguments.length - 1];"
            "fetch(document.getElementById('table').src).then(r => r.arrayBuffer()).then(b => {"
            "  const u = new Uint8Array(b); let s = '';"
            "  for (let i = 0; i < u.length; i += 8192) s += String.fromCharCode(...u.subarray(i, i + 8192));"
            "  done(btoa(s)); }).catch(e => done('ERROR ' + e));"
        )
        out = self.driver.execute_async_script(script)
        if out.startswith("ERROR"):
            raise RuntimeError(f"could not read the table image: {out}")
        return base64.b64decode(out)


def scene_prompt(preset: str, seed: int, image_size: tuple[int, int]) -> Any:
    """The env's own (human-like) prompt for scene ``seed`` of ``preset`` (upp-eval's seed stream)
    on an ``image_size`` image: points a test or a benchmark can click."""
    import dataclasses

    from upp.sim.config import EnvConfig
    from upp.sim.env import PushEnv
    from upp.sim.scenes import scene_sampler

    cfg = dataclasses.replace(EnvConfig(), image_width_px=image_size[0], image_height_px=image_size[1])
    env = PushEnv(cfg)
    try:
        env.reset(seed=seed, options={"scene": scene_sampler(preset, cfg, split="eval").sample(seed)})
        return env.prompt
    finally:
        env.close()
