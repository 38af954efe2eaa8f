"""Top-down trajectory plots of evaluation episodes: the EE's path (blue early, orange late), each
object's path with its start (thin) and end (thick) outline, P1 (blue ring) and P2 (green ring)
where the prompt points lie on the table, and the workspace. For a policy or for the scripted
expert on the same scenes, to see *how* an episode fails, not only that it did.

    MUJOCO_GL=egl python scripts/plot_trajectories.py cpu_x5_ft2 --setting table1/displacement --seeds 0 2 4 5
    MUJOCO_GL=egl python scripts/plot_trajectories.py expert --setting table1/displacement --seeds 0 2 4 5

Episodes are the evaluation's: the eval split's scene and prompt of each seed, upp-eval's sampler
noise for it (``--noise-seed``, default 0) and the default motion guard. A contact-rich rollout can
still part from the recorded one where float rounding differs (upp-eval batches two env slots; other
CPUs take other kernels): of four displacement seeds plotted, three retraced their recorded episode
exactly. Writes one PNG per seed and a sheet of all of them to ``--out``; prints each episode's
outcome as JSON lines.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import numpy as np
import torch

from upp import keys
from upp.models.object_encoder import ObjectTokenEncoder
from upp.sim.config import EnvConfig

PX_PER_M = 1000
COLOURS = [(0, 0, 200), (0, 150, 0), (200, 0, 0), (0, 150, 150), (150, 0, 150), (100, 100, 0)]  # BGR
BLOCK_HALF_M = (0.06, 0.015)


class Canvas:
    """The workspace seen from above: robot base at the bottom, world +x up, +y left."""

    def __init__(self, env: EnvConfig, margin_m: float = 0.02) -> None:
        (self.x0, self.x1), (self.y0, self.y1) = env.workspace_x_m, env.workspace_y_m
        self.m = margin_m
        h = int((self.x1 - self.x0 + 2 * margin_m) * PX_PER_M)
        w = int((self.y1 - self.y0 + 2 * margin_m) * PX_PER_M)
        self.image = np.full((h, w, 3), 235, np.uint8)
        cv2.rectangle(
            self.image, self.px((self.x1, self.y1)), self.px((self.x0, self.y0)), (190, 190, 190), 1
        )

    def px(self, xy: np.ndarray | tuple[float, float]) -> tuple[int, int]:
        return (
            round((self.y1 + self.m - xy[1]) * PX_PER_M),
            round((self.x1 + self.m - xy[0]) * PX_PER_M),
        )

    def path(self, xy: np.ndarray, colour=None) -> None:
        n = len(xy)
        for k in range(1, n):
            c = colour or (int(255 * k / n), 120, 255 - int(255 * k / n))
            cv2.line(self.image, self.px(xy[k - 1]), self.px(xy[k]), c, 1)

    def block(self, pose: np.ndarray, colour, thick: int) -> None:
        x, y, th = pose[:3]
        c, s = np.cos(th), np.sin(th)
        (hx, hy) = BLOCK_HALF_M
        corners = [
            (x + c * dx * hx - s * dy * hy, y + s * dx * hx + c * dy * hy)
            for dx, dy in ((1, 1), (1, -1), (-1, -1), (-1, 1))
        ]
        cv2.polylines(self.image, [np.array([self.px(p) for p in corners])], True, colour, thick)


def draw(
    env_config: EnvConfig, ee_xy: np.ndarray, objects: np.ndarray, goal: np.ndarray, title: str
) -> np.ndarray:
    """One plot: EE path (T, 2), object poses (T, N, 4), goal vector (8,)."""
    canvas = Canvas(env_config)
    for j in range(objects.shape[1]):
        if objects[0, j, 3] < 0.5:
            continue
        colour = COLOURS[j % len(COLOURS)]
        canvas.path(objects[:, j, :2], colour)
        canvas.block(objects[0, j], colour, 1)
        canvas.block(objects[-1, j], colour, 2)
    canvas.path(ee_xy)
    enc = ObjectTokenEncoder(
        env_config.table_camera, ee_relative_scale_m=0.1, goal_relative=True, pixel_direction=True
    )
    p1, p2 = enc.prompt_points(torch.as_tensor(goal, dtype=torch.float32)[None])
    for p, colour in ((p1[0].numpy(), (255, 0, 0)), (p2[0].numpy(), (0, 200, 0))):
        cv2.circle(canvas.image, canvas.px(p), 5, colour, 2)
    cv2.putText(canvas.image, title, (5, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    return canvas.image


def policy_episodes(policy_name: str, setting: str, seeds: list[int], noise_seed: int):
    """(seed, record, EE path, object poses, goal, env config) of the policy's evaluation episodes,
    run by upp-eval's own loop (``upp.eval.rollout.run_episodes``) over one recorded env slot."""
    import gymnasium as gym

    from upp.eval.episodes import EpisodeSpec
    from upp.eval.rollout import make_vector_env, run_episodes
    from upp.eval.run import env_config_for, make_eval_env
    from upp.runtime.guard import GuardConfig
    from upp.runtime.loading import load_policy_file

    class Recorded(gym.Wrapper):
        """Keeps every episode's EE positions and object poses (one list per reset)."""

        def __init__(self, env: gym.Env) -> None:
            super().__init__(env)
            self.paths: list[list[dict[str, np.ndarray]]] = []

        def _keep(self, obs: dict[str, np.ndarray]) -> None:
            self.paths[-1].append(
                {
                    "ee": obs[keys.STATE][:2].copy(),
                    "objects": obs[keys.ENV_STATE].reshape(-1, 4).copy(),
                    "goal": obs[keys.GOAL].copy(),
                }
            )

        def reset(self, **kwargs):
            obs, info = self.env.reset(**kwargs)
            self.paths.append([])
            self._keep(obs)
            return obs, info

        def step(self, action):
            out = self.env.step(action)
            self._keep(out[0])
            return out

    policy = load_policy_file(policy_name)
    env_config = env_config_for(EnvConfig(), policy.image_hw)
    recorded = Recorded(make_eval_env(env_config, policy.conditioning, None))
    envs = make_vector_env(lambda: recorded, 1)  # one slot: in this process
    specs = [EpisodeSpec(setting, seed, "human", record_video=False, group=setting) for seed in seeds]
    try:
        records = run_episodes(
            envs, policy.controller(1, "cpu", GuardConfig()), specs, policy.goal_keys, False, noise_seed
        )
    finally:
        envs.close()
    # One path per reset; the last reset, after the final episode, only idles the slot.
    for seed, record, path in zip(seeds, records, recorded.paths[: len(seeds)], strict=True):
        ee = np.array([p["ee"] for p in path])
        objects = np.array([p["objects"] for p in path])
        yield seed, record, ee, objects, path[0]["goal"], env_config


def expert_episodes(setting: str, seeds: list[int]):
    """The scripted expert on the same evaluation scenes."""
    from upp.sim.env import PushEnv
    from upp.sim.experts.rollout import run_expert_episode
    from upp.sim.scenes import scene_sampler

    env_config = EnvConfig(image_height_px=96, image_width_px=128)
    env = PushEnv(env_config)
    sampler = scene_sampler(setting, split="eval")  # the scenes upp-eval draws (upp.eval.episodes)
    for seed in seeds:
        ep = run_expert_episode(env, seed, scene=sampler.sample(seed), record=True)
        frames = ep.frames
        objects = frames[keys.ENV_STATE].reshape(len(frames[keys.STATE]), -1, 4)
        record = {"success": ep.success, "length": ep.length, "errors": ep.errors, "failure": ep.failure}
        yield seed, record, frames[keys.STATE][:, :2], objects, ep.prompt.goal_vector(), env_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policy", help="a checkpoint, an exported file, a shipped name, or 'expert'")
    ap.add_argument("--setting", default="table1/displacement", help="a scene preset (upp.sim.scenes)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    ap.add_argument("--noise-seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("outputs/trajectories"))
    a = ap.parse_args()
    torch.set_num_threads(1)
    a.out.mkdir(parents=True, exist_ok=True)
    who = "expert" if a.policy == "expert" else Path(a.policy).stem
    episodes = (
        expert_episodes(a.setting, a.seeds)
        if a.policy == "expert"
        else policy_episodes(a.policy, a.setting, a.seeds, a.noise_seed)
    )
    images = []
    stem = a.setting.replace("/", "_")
    for seed, record, ee, objects, goal, env_config in episodes:
        title = f"{who} {a.setting} seed {seed}: {'success' if record['success'] else 'fail'}, {record['length']} ticks"
        image = draw(env_config, ee, objects, goal, title)
        cv2.imwrite(str(a.out / f"{stem}_{seed}.png"), image)
        images.append(image)
        print(
            json.dumps(
                {
                    "seed": seed,
                    "success": bool(record["success"]),
                    "length": int(record["length"]),
                    "errors": record["errors"],
                }
            )
        )
    if len(images) % 2:
        images.append(np.full_like(images[0], 255))
    sheet = np.vstack([np.hstack(images[i : i + 2]) for i in range(0, len(images), 2)])
    cv2.imwrite(str(a.out / f"{stem}_sheet.png"), sheet)


if __name__ == "__main__":
    main()
