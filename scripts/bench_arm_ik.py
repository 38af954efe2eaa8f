"""Benchmark the OM-Y IK over the workspace box at the push height; prints one JSON object.

- ``grid``: every point of a ``--step`` (1 cm) grid over x 0.15-0.45, y -0.30..0.30 m (world), z =
  the push height 0.008 m, tool down, for each of ``--yaws``, solved from ONE seed (the sim's home
  pose; no step limit): the fraction reached (position error < 1 mm and orientation error < 1 deg;
  goal >= 99 %), mean / max errors of the reached points, iterations and time per solve. Run for
  the simulated base (92 mm below the table, ``upp.arm.kinematics.SIM_BASE_POS_M``) and, for
  comparison, for a base standing on the table (the real rig) from the rig's push start pose
  (first yaw only: at tool down the yaw turns joint6 alone).
- ``ticks``: IK as the arm env runs it, seeded with the previous tick's joints under the per-tick
  joint-step limit, along random 10 Hz paths (2 cm and 0.2 rad per tick, the env's limits): time
  per tick and the fraction of held ticks.

Times are wall clock (``time_ms``) and this process's CPU time (``cpu_ms_mean``, less sensitive to
other jobs on a shared machine; ``loadavg_1min`` says how shared it was).
- ``tracking``: the arm env's EE lag behind its target while driven at 20 cm/s (mm).

    python scripts/bench_arm_ik.py [--step 0.01] [--yaws 0 1.5708 -2.5 3.1416] [--paths 20]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from typing import Any

import numpy as np

from upp.arm import ik
from upp.arm import kinematics as k
from upp.sim.config import EnvConfig

ROT_OK_RAD = math.radians(1.0)
POS_OK_M = 1e-3


def grid_points(step_m: float, env: EnvConfig) -> np.ndarray:
    """(N, 2) world xy of the grid over the workspace box (edges included)."""
    (x0, x1), (y0, y1) = env.workspace_x_m, env.workspace_y_m
    xs = np.arange(x0, x1 + step_m / 2, step_m)
    ys = np.arange(y0, y1 + step_m / 2, step_m)
    return np.array([(x, y) for x in xs for y in ys])


def grid(base_pos_m: tuple[float, float, float], seed: np.ndarray, step_m: float, yaws: list[float]) -> dict:
    env = EnvConfig()
    pts = grid_points(step_m, env)
    cfg = ik.IKConfig()
    pos_err, rot_err, iters, times, cpu, reached = [], [], [], [], [], 0
    for yaw in yaws:
        for x, y in pts:
            target = k.world_to_base([x, y, env.ee_height_m], base_pos_m)
            t0, c0 = time.perf_counter(), time.process_time()
            res = ik.solve(target, yaw, seed, cfg, max_joint_step_rad=None)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            iters.append(res.iters)
            if res.ok and res.pos_err_m < POS_OK_M and res.rot_err_rad < ROT_OK_RAD:
                reached += 1
                pos_err.append(res.pos_err_m)
                rot_err.append(res.rot_err_rad)
    n = len(pts) * len(yaws)
    return {
        "base_pos_m": list(base_pos_m),
        "points": int(n),
        "reached_fraction": reached / n,
        "pos_err_mm": {"mean": 1e3 * float(np.mean(pos_err)), "max": 1e3 * float(np.max(pos_err))},
        "rot_err_deg": {
            "mean": math.degrees(float(np.mean(rot_err))),
            "max": math.degrees(float(np.max(rot_err))),
        },
        "iters": {"mean": float(np.mean(iters)), "max": int(np.max(iters))},
        "time_ms": {"mean": 1e3 * float(np.mean(times)), "p95": 1e3 * float(np.percentile(times, 95))},
        "cpu_ms_mean": 1e3 * float(np.mean(cpu)),
    }


def ticks(n_paths: int, length: int, rng: np.random.Generator) -> dict:
    """Random planar paths at the env's per-tick limits, IK seeded with the previous joints."""
    env = EnvConfig()
    base = k.SIM_BASE_POS_M
    cfg = ik.IKConfig()
    (x0, x1), (y0, y1) = env.workspace_x_m, env.workspace_y_m
    times, cpu, held, iters = [], [], 0, []
    for _ in range(n_paths):
        xy = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        yaw = float(rng.uniform(-math.pi, math.pi))
        q = ik.solve(
            k.world_to_base([*xy, env.ee_height_m], base), yaw, k.Q_SIM_HOME, cfg, max_joint_step_rad=None
        ).q
        heading = rng.uniform(-math.pi, math.pi)
        for _ in range(length):
            heading += rng.normal(0, 0.3)
            xy = np.clip(
                xy + env.max_step_m * np.array([math.cos(heading), math.sin(heading)]), [x0, y0], [x1, y1]
            )
            yaw += float(rng.uniform(-env.max_yaw_step_rad, env.max_yaw_step_rad))
            t0, c0 = time.perf_counter(), time.process_time()
            res = ik.solve(k.world_to_base([*xy, env.ee_height_m], base), yaw, q, cfg)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
            iters.append(res.iters)
            held += not res.ok
            q = res.q
    return {
        "ticks": len(times),
        "held_fraction": held / len(times),
        "iters_mean": float(np.mean(iters)),
        "time_ms": {"mean": 1e3 * float(np.mean(times)), "p95": 1e3 * float(np.percentile(times, 95))},
        "cpu_ms_mean": 1e3 * float(np.mean(cpu)),
    }


def tracking(n_ticks: int = 40) -> dict:
    """EE lag (mm) behind the target while the arm env drives a line at the step limit (20 cm/s)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from upp.arm.env import ArmPushEnv
    from upp.sim.spec import ObjectSpec, SceneSpec, TaskSpec

    scene = SceneSpec(
        (ObjectSpec(0.42, 0.25, 0.0),),
        TaskSpec("displacement", 0, goal_xy_m=(0.42, 0.1)),
        ee_start_xy_m=(0.17, -0.2),
    )
    env = ArmPushEnv()
    obs, _ = env.reset(seed=0, options={"scene": scene})
    action = obs["observation.state"].astype(np.float64)
    lag, t_step = [], []
    for _ in range(n_ticks):
        action[0] = min(0.45, action[0] + 0.02 * 0.8)
        action[1] = min(0.30, action[1] + 0.02 * 0.6)
        t0 = time.perf_counter()
        pose, *_ = env.step_state(action)
        t_step.append(time.perf_counter() - t0)
        lag.append(float(np.linalg.norm(pose[:2] - env.ee_target()[:2])))
    env.close()
    return {
        "lag_mm": {"mean": 1e3 * float(np.mean(lag)), "max": 1e3 * float(np.max(lag))},
        "step_state_ms": 1e3 * float(np.mean(t_step)),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--step", type=float, default=0.01, help="grid step (m)")
    ap.add_argument("--yaws", type=float, nargs="+", default=[0.0, 1.5708, -2.5, 3.1416])
    ap.add_argument("--paths", type=int, default=20, help="random paths of the ticks section")
    ap.add_argument("--length", type=int, default=100, help="ticks per path")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if not args.step > 0 or args.paths < 1 or args.length < 1:
        raise SystemExit(
            f"--step must be > 0 and --paths, --length >= 1, got {args.step}, {args.paths}, {args.length}"
        )
    load = os.getloadavg()[0]
    result = {
        "grid_sim_base": grid(k.SIM_BASE_POS_M, k.Q_SIM_HOME, args.step, args.yaws),
        # yaw turns joint6 alone at tool down: one yaw shows where a base on the table reaches
        "grid_base_on_table": grid((0.0, 0.0, 0.0), k.Q_PUSH_START, args.step, args.yaws[:1]),
        "ticks": ticks(args.paths, args.length, np.random.default_rng(args.seed)),
        "tracking": tracking(),
        "yaws_rad": args.yaws,
        "step_m": args.step,
        "loadavg_1min": [load, os.getloadavg()[0]],
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
