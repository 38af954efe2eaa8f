"""The prompt page's frame rate while a policy runs, measured in a real headless Chromium; JSON.

Starts ``python -m upp.gui`` on a free port, opens the page, clicks the scene's own (human-like)
prompt, runs ``--max-steps`` ticks and reads what the page measured and what the server logged:

- ``page_fps``: table frames per second the page received between the run's first and last frame;
- ``server_ticks_per_s``: control ticks per wall-clock second of the run (the pacing's target is
  ``10 * speed``; ``--speed 0`` runs as fast as the machine goes);
- ``ticks_per_cpu_s``: ticks per second of the server's CPU time (all its threads: simulator,
  renders, JPEG encoding, policy, the video encoder), what one free core would deliver;
- ``load_avg_1min``: the machine's load while it ran (other jobs share the cores).

Run: MUJOCO_GL=egl python scripts/bench_gui.py [--speed 1] [--max-steps 100] [--policy cpu_x3]
     [--screenshot docs/gui.png]   (also saves the page at the end of the run, for the README)
"""

from __future__ import annotations

import argparse
import json
import os
import re
import tempfile
import time
from pathlib import Path

from upp.gui.headless import Page, chromium, scene_prompt, server_url, spawn_server


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--max-steps", type=int, default=100)
    parser.add_argument("--policy", default="cpu_x3")
    parser.add_argument("--preset", default="table1/grouping")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--screenshot", type=Path, default=None, help="save the page at the end of the run here"
    )
    parser.add_argument("--window", default="1420,900", help="browser window width,height")
    args = parser.parse_args(argv)

    with tempfile.TemporaryDirectory(prefix="upp-bench-gui-") as tmp:
        log = Path(tmp) / "server.log"
        overrides = [
            f"output_dir={tmp}/out",
            f"hydra.run.dir={tmp}/hydra",
            f"policy={args.policy}",
            f"preset={args.preset}",
            f"seed={args.seed}",
            f"run.max_steps={args.max_steps}",
            f"run.speed={args.speed}",
        ]
        proc = spawn_server(overrides, log)
        driver = chromium(Path(tmp) / "profile", tuple(int(v) for v in args.window.split(",")))
        try:
            page = Page(driver, server_url(proc, log))
            page.wait_ready(300)
            image_size = tuple(driver.execute_script("return state.policy.image_size"))  # the policy's
            page.click_prompt(scene_prompt(args.preset, args.seed, image_size))
            page.press("run")
            page.wait(lambda: page.text("phase") == "running", 60, "the run to start")
            page.wait(
                lambda: page.data("run-fps", "fps"),
                60 + 2 * args.max_steps / max(args.speed, 0.5),
                "the outcome",
            )
            page_fps = float(page.data("run-fps", "fps"))
            frames = int(re.match(r"(\d+) table frames", page.text("run-fps")).group(1))
            outcome = page.data("outcome", "outcome")
            if args.screenshot is not None:
                args.screenshot.parent.mkdir(parents=True, exist_ok=True)
                driver.save_screenshot(str(args.screenshot))
        finally:
            driver.quit()
            proc.send_signal(2)
            proc.wait(60)
        text = log.read_text()
    m = re.search(r"after (\d+) ticks in ([\d.]+) s \(([\d.]+) s of CPU\)", text)
    ticks, wall, cpu = int(m.group(1)), float(m.group(2)), float(m.group(3))
    result = {
        "policy": args.policy,
        "speed": args.speed,
        "ticks": ticks,
        "page_frames": frames,
        "page_fps": round(page_fps, 2),
        "server_ticks_per_s": round(ticks / wall, 2),
        "ticks_per_cpu_s": round(ticks / cpu, 2),
        "outcome": outcome,
        "load_avg_1min": os.getloadavg()[0],
        "cpu_count": os.cpu_count(),
        "server_exit_code": proc.returncode,
        "when": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
