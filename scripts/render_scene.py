"""Render both camera views of a scene to PNG with the prompt drawn on the table view.

Example (README):
    MUJOCO_GL=egl python scripts/render_scene.py --preset table1/singulation --seed 0 --out outputs/scene.png

Writes ``<out>`` (table | wrist side by side) and prints the scene, prompt and resolved task as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2

from upp import keys
from upp.sim import EnvConfig, PushEnv, RenderConfig, preset_names
from upp.viz import compose_frame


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
    args = parser.parse_args(argv)

    render = RenderConfig(shadows=args.hq, antialias=args.hq)
    env = PushEnv(EnvConfig(scene=args.preset, scene_split=args.split, render=render))
    try:
        obs, info = env.reset(seed=args.seed, options={"prompt_kind": args.prompt_kind})
        frame = compose_frame(obs[keys.IMAGE_TABLE], obs[keys.IMAGE_WRIST], prompt=info["prompt"])
    finally:
        env.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), frame[..., ::-1]):
        raise OSError(f"could not write {args.out}")
    report = {
        "out": str(args.out),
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
