"""Time one Fast Graspability call (with the multi-object ranking) and the height-map build;
prints one JSON object.

The map is the default cleaning grid (the workspace plus margins, 2.5 mm cells); the scene holds
four 120 x 30 x 30 mm blocks, two of them aligned side by side. Medians over ``--repeats`` calls
after a warm-up, on ``--threads`` OpenCV threads. Usage:

    python scripts/bench_graspability.py                    # default settings
    python scripts/bench_graspability.py --n-angles 18 --res-mm 2
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import cv2

from upp.clean.graspability import GraspabilityConfig, GraspEvaluator, TopGrid, block_height_map

BLOCKS = [
    (0.30, -0.02, 0.1, 0.12, 0.03, 0.03),
    (0.30, 0.02, 0.1, 0.12, 0.03, 0.03),
    (0.38, 0.15, 1.0, 0.12, 0.03, 0.03),
    (0.22, -0.15, 2.0, 0.12, 0.03, 0.03),
]


def _median_s(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--n-angles", type=int, default=GraspabilityConfig().n_angles)
    parser.add_argument("--res-mm", type=float, default=2.5)
    parser.add_argument(
        "--render", action="store_true", help="also time the depth render + height map in MuJoCo"
    )
    args = parser.parse_args()
    cv2.setNumThreads(args.threads)
    grid = TopGrid.covering((0.12, 0.48), (-0.32, 0.32), args.res_mm / 1000)
    config = GraspabilityConfig(n_angles=args.n_angles)
    t0 = time.perf_counter()
    evaluator = GraspEvaluator(grid, config=config)
    build_s = time.perf_counter() - t0
    height, labels = block_height_map(grid, BLOCKS)
    best = evaluator.evaluate(height, labels)[0]
    out = {
        "grid_cells": list(grid.shape),
        "res_mm": args.res_mm,
        "n_angles": args.n_angles,
        "openings_m": list(config.openings_m),
        "threads": args.threads,
        "kernel_build_s": round(build_s, 4),
        "evaluate_s": round(_median_s(lambda: evaluator.evaluate(height, labels), args.repeats), 4),
        "evaluate_no_labels_s": round(_median_s(lambda: evaluator.evaluate(height), args.repeats), 4),
        "best": best.as_dict(),
    }
    if args.render:
        from upp.clean.env import CleanEnv
        from upp.clean.heightmap import top_down_maps
        from upp.sim.spec import ObjectSpec, SceneSpec, TaskSpec

        scene = SceneSpec(tuple(ObjectSpec(*b[:3]) for b in BLOCKS), TaskSpec("grouping", 0, target_index=1))
        env = CleanEnv()
        env.reset(seed=0, options={"scene": scene})

        def render_map() -> None:
            depth, seg = env.depth_and_segmentation()
            top_down_maps(depth, seg, env.table_camera, grid)

        out["render_and_height_map_s"] = round(_median_s(render_map, args.repeats), 4)
        env.close()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
