"""Make a camera-only policy from an object-pose policy and a trained block detector
(upp.perception.compose): the policy's object-pose encoder reads the detector's view of the table
image instead of the simulator's poses.

    python scripts/camera_policy.py --policy cpu_x3 --detector outputs/detector.pt --out outputs/cpu_x3_cam.ckpt
    upp-eval checkpoint=outputs/cpu_x3_cam.ckpt
    python scripts/camera_policy.py --policy my.ckpt --detector cpu_x3_36k_cam --out my_cam.ckpt  # its detector
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from upp.perception.compose import compose_camera_policy


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", required=True, help="object-pose policy: a .ckpt or a shipped name (cpu_x3)")
    p.add_argument(
        "--detector",
        required=True,
        help="detector weights from scripts/train_detector.py, or a camera-only checkpoint / shipped "
        "name (cpu_x3_36k_cam) whose detector to reuse",
    )
    p.add_argument("--out", required=True, help="camera-only checkpoint to write (.ckpt)")
    args = p.parse_args(argv)
    sources = compose_camera_policy(args.policy, args.detector, args.out)
    print(json.dumps({"out": str(Path(args.out).resolve()), **sources}, indent=2, default=str))


if __name__ == "__main__":
    main()
