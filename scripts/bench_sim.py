"""Simulator throughput on one CPU core, printed as JSON.

- ``ticks_per_s``: 10 Hz control ticks of ``PushEnv.step`` (50 physics steps at 2 ms plus the
  table and wrist renders at 320x240), with a random-walk pushing action in a Table II scene.
- ``state_ticks_per_s``: the same ticks without rendering (``step_state``).
- ``physics_steps_per_s``: raw ``mj_step`` calls on the same scene.
- ``render_pairs_per_s``: table + wrist renders of the current state.
- ``reset_s``: mean ``reset`` time (scene sampling, model build, settling, I0 and prompt).

Rates are per second of this process's CPU time (all its threads, render threads included), so
they measure what one core delivers even when other jobs share the machine; ``*_wall`` rates
divide by wall-clock time instead and equal the CPU rates on an otherwise idle core.

Run: MUJOCO_GL=egl python scripts/bench_sim.py [--ticks 300] [--hq] [--cores 1]
The process (and llvmpipe's render threads, via LP_NUM_THREADS) is pinned to ``--cores`` cores.
"""

from __future__ import annotations

import argparse
import json
import os
import time


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--ticks", type=int, default=300)
    parser.add_argument("--resets", type=int, default=10)
    parser.add_argument("--renders", type=int, default=200)
    parser.add_argument("--physics-steps", type=int, default=20_000)
    parser.add_argument("--scene", default="table2/displacement_5")
    parser.add_argument("--hq", action="store_true", help="shadows and 4x multisampling")
    parser.add_argument("--cores", type=int, default=1)
    args = parser.parse_args(argv)

    # Pin before any GL or MuJoCo import, so that render threads inherit the affinity.
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[: args.cores]))
    os.environ["LP_NUM_THREADS"] = str(args.cores)
    os.environ.setdefault("MUJOCO_GL", "egl")

    import mujoco
    import numpy as np

    from upp.sim import EnvConfig, PushEnv, RenderConfig, yaw_quat

    cfg = EnvConfig(
        scene=args.scene, scene_split="eval", render=RenderConfig(shadows=args.hq, antialias=args.hq)
    )
    env = PushEnv(cfg)
    rng = np.random.default_rng(0)

    def action() -> np.ndarray:
        t = env.ee_target()
        xy = t[:2] + rng.uniform(-0.02, 0.02, 2)
        return np.array([*xy, cfg.ee_height_m, *yaw_quat(float(rng.uniform(-0.5, 0.5)))])

    def timed(fn, n: int) -> tuple[float, float]:
        """(n per CPU second, n per wall second) of calling ``fn`` once."""
        c0, w0 = time.process_time(), time.perf_counter()
        fn()
        return n / (time.process_time() - c0), n / (time.perf_counter() - w0)

    def run_ticks(step) -> None:
        env.reset(seed=0)
        done = False
        for n in range(args.ticks):
            if done:
                env.reset(seed=n)
            _, _, term, trunc, _ = step(action())
            done = term or trunc

    def resets() -> None:
        for s in range(args.resets):
            env.reset(seed=s)

    def renders() -> None:
        for _ in range(args.renders):
            env.observe()

    env.reset(seed=0)  # warm up GL
    reset_rate, _ = timed(resets, args.resets)
    ticks, ticks_wall = timed(lambda: run_ticks(env.step), args.ticks)
    state_ticks, _ = timed(lambda: run_ticks(env.step_state), args.ticks)
    render_pairs, _ = timed(renders, args.renders)

    model, data = env.model, mujoco.MjData(env.model)
    mujoco.mj_copyData(data, model, env.data)
    n_phys = args.physics_steps
    physics, physics_wall = timed(lambda: [mujoco.mj_step(model, data) for _ in range(n_phys)], n_phys)
    env.close()

    report = {
        "ticks_per_s": round(ticks, 1),
        "ticks_per_s_wall": round(ticks_wall, 1),
        "state_ticks_per_s": round(state_ticks, 1),
        "physics_steps_per_s": round(physics, 0),
        "physics_steps_per_s_wall": round(physics_wall, 0),
        "render_pairs_per_s": round(render_pairs, 1),
        "reset_s": round(1.0 / reset_rate, 4),
        "scene": args.scene,
        "objects": env.scene.n_objects,
        "image": f"{cfg.image_width_px}x{cfg.image_height_px}",
        "substeps_per_tick": cfg.substeps,
        "hq": args.hq,
        "cores": args.cores,
        "mujoco": mujoco.__version__,
        "gl": os.environ["MUJOCO_GL"],
        "target_ticks_per_s": 100,
    }
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
