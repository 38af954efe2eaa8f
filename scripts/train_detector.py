"""Train the block detector (upp.models.detector) on a dataset's table frames, supervised by the
simulator's object poses, and report its accuracy in table metres on held-out episodes (JSON).

    python scripts/train_detector.py --data outputs/datasets/small --out outputs/detector.pt --steps 3000

The frames are the policy's frame cache (decoded once, shared with ``upp-train`` on the same
dataset and resolution); the calibration is the env's default table camera unless ``--env-config``
names an env YAML. Weights are written atomically with their figures and the command.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import torch

from upp.data.datamodule import default_cache_dir
from upp.models.detector import BlockDetector
from upp.models.table_projection import TableProjection
from upp.perception.training import evaluate_detector, load_detector_data, save_detector, train_detector
from upp.sim.config import EnvConfig


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", required=True, help="dataset folder (LeRobot v3, with environment_state)")
    p.add_argument("--out", required=True, help="detector weights to write (.pt)")
    p.add_argument("--cache-root", default="outputs/cache", help="frame cache root (as data.cache_root)")
    p.add_argument("--height", type=int, default=96)
    p.add_argument("--width", type=int, default=128)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--val-fraction", type=float, default=0.1)
    p.add_argument("--eval-frames", type=int, default=4000, help="held-out frames measured (evenly spaced)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(asctime)s] %(message)s")
    torch.set_num_threads(args.threads)
    root = Path(args.data)
    data = load_detector_data(
        root,
        default_cache_dir(root, Path(args.cache_root)),
        (args.height, args.width),
        args.val_fraction,
        args.seed,
    )
    projection = TableProjection(EnvConfig().table_camera)
    detector = BlockDetector()
    t0 = time.monotonic()
    history = train_detector(data, projection, detector, args.steps, args.batch_size, args.lr, args.seed)
    train_s = time.monotonic() - t0
    every = max(1, len(data.val_rows) // args.eval_frames)
    figures = evaluate_detector(data, projection, detector, data.val_rows[::every])
    meta = {
        "data": str(root.resolve()),
        "image_hw": [args.height, args.width],
        "steps": args.steps,
        "batch_size": args.batch_size,
        "train_s": round(train_s, 1),
        "samples_per_s": round(args.steps * args.batch_size / train_s, 1),
        "val_episodes_frames": len(data.val_rows),
        "val": figures,
        "final_loss": history[-1] if history else None,
        "command": " ".join(sys.argv),
    }
    save_detector(args.out, detector, meta)
    print(json.dumps(meta, indent=2))
    return meta


if __name__ == "__main__":
    main()
