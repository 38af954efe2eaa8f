"""Run an exported policy (``upp-export``) in a 10 Hz control loop with torch alone.

``ExportedController`` needs only torch and numpy: it is what a robot-side process (e.g. a ROS 2
node on the OM-Y) would run. It keeps the last T_obs observations, asks the exported sampler for a
chunk every T_exec ticks and returns one 7-D EE pose per tick. ``main`` drives it in PushEnv, the
simulated stand-in for the arm, paced at the control rate:

    MUJOCO_GL=egl python scripts/deploy_exported.py policy.pt --setting table1/displacement --seed 0 --realtime

It prints JSON: success, ticks, and the controller's per-tick latency (mean / p99 / max, ms).
An exported file is a program (``torch.jit.load`` runs its code): load only files you trust, and
check their sha256 against the one upp-export printed.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import deque
from pathlib import Path

import numpy as np
import torch

META_FILE = "upp_export.json"  # the metadata the exporter stores in the archive
CAMERA_PREFIX = "observation.images."


class ExportedController:
    """Torch-only closed-loop controller over an exported chunk sampler."""

    def __init__(self, path: str | Path, device: str = "cpu", seed: int = 0) -> None:
        files = {META_FILE: ""}
        self.module = torch.jit.load(str(path), map_location=device, _extra_files=files)
        self.meta = json.loads(files[META_FILE] or "{}")
        if not self.meta:
            raise ValueError(f"{path}: no {META_FILE} in the archive; was it written by upp-export?")
        self.names = [n for n in self.meta["inputs"] if n != "noise"]
        self.goal_names = [n for n in self.names if n in ("goal", "observation.images.goal")]
        self.obs_names = [n for n in self.names if n not in self.goal_names]
        self.n_obs = int(self.meta["n_obs_steps"])
        self.n_exec = int(self.meta["n_action_steps"])
        self.horizon = int(self.meta["output"]["shape"][1])
        self.device = torch.device(device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.history: deque[dict[str, torch.Tensor]] = deque(maxlen=self.n_obs)
        self.queue: deque[np.ndarray] = deque()
        self.goal: dict[str, torch.Tensor] = {}

    def reset(self, goal: dict[str, np.ndarray]) -> None:
        """New episode: ``goal`` holds the goal vector (8,) or the goal image (H, W, 3) uint8."""
        missing = [n for n in self.goal_names if n not in goal]
        if missing:
            raise KeyError(f"the policy needs goal entries {missing}, got {sorted(goal)}")
        self.goal = {n: self._tensor(n, goal[n])[None] for n in self.goal_names}
        self.history.clear()
        self.queue.clear()

    def _tensor(self, name: str, x: np.ndarray) -> torch.Tensor:
        t = torch.from_numpy(np.ascontiguousarray(x)).to(self.device)
        if name.startswith(CAMERA_PREFIX):
            return t.permute(2, 0, 1)  # (H, W, 3) uint8 -> (3, H, W)
        return t.float()

    @torch.no_grad()
    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """One tick: the observation (camera images (H, W, 3) uint8, state (7,)) -> EE pose (7,)."""
        frame = {n: self._tensor(n, obs[n]) for n in self.obs_names}
        if not self.history:
            self.history.extend([frame] * self.n_obs)  # pad the window with the first observation
        else:
            self.history.append(frame)
        if not self.queue:
            window = [torch.stack([f[n] for f in self.history])[None] for n in self.obs_names]
            goal = [self.goal[n] for n in self.goal_names]
            noise = torch.randn(1, self.horizon, 7, generator=self.generator, device=self.device)
            chunk = self.module(*window, *goal, noise)[0].cpu().numpy()  # (T_pred, 7)
            self.queue.extend(chunk[: self.n_exec])
        return self.queue.popleft()


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policy", type=Path, help="a .pt file written by upp-export")
    parser.add_argument("--setting", default="table1/displacement", help="scene preset (upp.sim.scenes)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation-stream scene seed")
    parser.add_argument("--realtime", action="store_true", help="pace the loop at the control rate")
    parser.add_argument("--time-limit", type=float, default=None, help="episode length cap, s")
    args = parser.parse_args(argv)

    import dataclasses

    from upp.eval.goal_image import expert_goal_image  # the simulated rig: not needed on a robot
    from upp.sim.config import EnvConfig
    from upp.sim.env import PushEnv
    from upp.sim.scenes import scene_sampler

    controller = ExportedController(args.policy, seed=args.seed)
    h, w = controller.meta["image_shape"]
    config = dataclasses.replace(EnvConfig(), image_height_px=h, image_width_px=w)
    if args.time_limit is not None:
        config = dataclasses.replace(config, time_limit_s=args.time_limit)
    env = PushEnv(config)
    obs, info = env.reset(
        seed=args.seed, options={"scene": scene_sampler(args.setting, split="eval").sample(args.seed)}
    )
    goal = {"goal": info["prompt"].goal_vector()}
    if "observation.images.goal" in controller.goal_names:
        goal["observation.images.goal"] = expert_goal_image(env, info)
    controller.reset(goal)
    period, latencies, done, next_tick = 1.0 / config.control_hz, [], False, time.monotonic()
    while not done:
        t0 = time.monotonic()
        action = controller(obs)
        latencies.append(1000 * (time.monotonic() - t0))
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        if args.realtime:
            next_tick += period
            time.sleep(max(0.0, next_tick - time.monotonic()))
    env.close()
    lat = np.asarray(latencies)
    result = {
        "success": bool(info["success"]),
        "ticks": int(info["tick"]),
        "errors": {k: float(v) for k, v in info["errors"].items()},
        "latency_ms": {
            "mean": float(lat.mean()),
            "p99": float(np.percentile(lat, 99)),
            "max": float(lat.max()),
        },
        "control_hz": config.control_hz,
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
