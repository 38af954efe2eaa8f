"""Render both camera views of a scene to PNG with the prompt drawn on the table view, and
optionally an mp4 of a straight probe push with the fingers' paths drawn.

Example (README):
    MUJOCO_GL=egl python scripts/render_scene.py --preset table1/singulation --seed 0 --out outputs/scene.png
    MUJOCO_GL=egl python scripts/render_scene.py --preset table1/displacement --video outputs/probe.mp4

Prints the scene, prompt and resolved task as JSON. The probe push is not an expert: it drives
the gripper from its start straight through the source object for ``--ticks`` ticks at 5 cm/s.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import numpy as np

from upp import keys
from upp.sim import EnvConfig, PushEnv, RenderConfig, preset_names, yaw_quat
from upp.viz import EpisodeVideoWriter, compose_frame


def probe_video(env: PushEnv, obs: dict, path: Path, ticks: int) -> int:
    """Record a straight push through the source object; returns the number of frames."""
    src = env.object_poses()[env.task.source_index, :2]
    start = env.ee_target()[:2]
    heading = (src - start) / np.linalg.norm(src - start)
    yaw = float(np.arctan2(heading[1], heading[0]))
    tips = [env.fingertip_positions()]
    with EpisodeVideoWriter(path, fps=env.config.control_hz) as video:
        for k in range(ticks + 1):
            paths = env.table_camera.project(np.stack(tips))  # (T, 2, 2): left, right
            video.add(
                compose_frame(
                    obs[keys.IMAGE_TABLE], obs[keys.IMAGE_WRIST], env.prompt, (paths[:, 0], paths[:, 1])
                )
            )
            if k == ticks:
                break
            xy = start + 0.005 * (k + 1) * heading
            obs, _, terminated, truncated, _ = env.step(
                np.array([*xy, env.config.ee_height_m, *yaw_quat(yaw)])
            )
            tips.append(env.fingertip_positions())
            if terminated or truncated:
                ticks = k + 1
    return video.n_frames


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--preset", default="table1/singulation", choices=preset_names())
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--split", default="eval", choices=["train", "eval"])
    parser.add_argument("--prompt-kind", default="human", choices=["human", "vlm"])
    parser.add_argument("--hq", action="store_true", help="shadows and anti-aliasing")
    parser.add_argument("--out", type=Path, default=Path("outputs/scene.png"))
    parser.add_argument("--video", type=Path, default=None, help="also record a probe push to this mp4")
    parser.add_argument("--ticks", type=int, default=40)
    args = parser.parse_args(argv)

    render = RenderConfig(shadows=args.hq, antialias=args.hq)
    env = PushEnv(
        EnvConfig(scene=args.preset, scene_split=args.split, render=render, terminate_on_success=False)
    )
    try:
        obs, info = env.reset(seed=args.seed, options={"prompt_kind": args.prompt_kind})
        frame = compose_frame(obs[keys.IMAGE_TABLE], obs[keys.IMAGE_WRIST], prompt=info["prompt"])
        args.out.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(args.out), frame[..., ::-1]):
            raise OSError(f"could not write {args.out}")
        frames = probe_video(env, obs, args.video, args.ticks) if args.video else 0
    finally:
        env.close()
    report = {
        "out": str(args.out),
        "video": str(args.video) if args.video else None,
        "video_frames": frames,
        "preset": args.preset,
        "seed": args.seed,
        "prompt": {"task": info["prompt"].task, "u1": info["prompt"].u1, "u2": info["prompt"].u2},
        "task": {k: v for k, v in info["task"].__dict__.items() if v is not None},
        "object_poses": info["object_poses"].round(4).tolist(),
        "errors": info["errors"],
    }
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
