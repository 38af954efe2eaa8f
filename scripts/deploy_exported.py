"""Run an exported policy (``upp-export``) in a 10 Hz control loop, as a robot-side process would.

The loop is upp's runtime layer and nothing else: :func:`upp.runtime.loading.load_policy_file`
loads the TorchScript file (torch and numpy only: no simulator, no Lightning), the one
receding-horizon controller asks it for a chunk every T_exec ticks, and every pose leaves through
the motion guard (workspace box, z floor, step limit, NaN rejection), whose interventions are
counted in the printed JSON. ``main`` drives it in PushEnv, the simulated stand-in for the arm,
paced at the control rate:

    MUJOCO_GL=egl python scripts/deploy_exported.py policy.pt --setting table1/displacement --seed 0 --realtime
    MUJOCO_GL=egl python scripts/deploy_exported.py cpu_x3.pt     # a shipped policy's export (upp.weights)

It prints JSON: success, ticks, the guard's counts and the controller's per-tick latency
(mean / p99 / max, ms). An exported ``.pt`` is a program: run only files you trust (its sha256 is
printed too, to check against the model card).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from upp import keys
from upp.runtime.controller import env_tensor
from upp.runtime.guard import GuardConfig
from upp.runtime.loading import load_policy_file


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "policy", help="a .pt file written by upp-export (or a .ckpt), or a shipped name (cpu_x3.pt)"
    )
    parser.add_argument("--setting", default="table1/displacement", help="scene preset (upp.sim.scenes)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation-stream scene seed")
    parser.add_argument("--realtime", action="store_true", help="pace the loop at the control rate")
    parser.add_argument("--time-limit", type=float, default=None, help="episode length cap, s")
    args = parser.parse_args(argv)

    import dataclasses

    from upp.sim.config import EnvConfig
    from upp.sim.env import PushEnv
    from upp.sim.experts.goal_image import expert_goal_image  # the simulated rig: not needed on a robot
    from upp.sim.scenes import scene_sampler

    policy = load_policy_file(args.policy)
    controller = policy.controller(1, "cpu", GuardConfig())
    h, w = policy.image_hw
    config = dataclasses.replace(EnvConfig(), image_height_px=h, image_width_px=w)
    if args.time_limit is not None:
        config = dataclasses.replace(config, time_limit_s=args.time_limit)
    env = PushEnv(config)
    obs, info = env.reset(
        seed=args.seed, options={"scene": scene_sampler(args.setting, split="eval").sample(args.seed)}
    )
    goal = {keys.GOAL: info["prompt"].goal_vector()}
    if keys.GOAL_IMAGE in policy.goal_keys:
        goal[keys.GOAL_IMAGE] = expert_goal_image(env, info)
    controller.reset(0, {k: env_tensor(k, goal[k]) for k in policy.goal_keys}, noise_seed=args.seed)
    wanted = (*policy.observation_keys, keys.STATE)
    period, latencies, done, next_tick = 1.0 / config.control_hz, [], False, time.monotonic()
    while not done:
        t0 = time.monotonic()
        full = {**obs, keys.ENV_STATE: keys.env_state_vector(info["object_poses"])}
        action = controller.act({k: env_tensor(k, np.asarray(full[k]))[None] for k in wanted})[0].numpy()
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
        "guard": controller.guard_report(0),
        "file_sha256": policy.describe.get("file_sha256"),
    }
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
