"""Evaluate a policy end to end through the robot path: upp-deploy on the simulated OM-Y.

Each episode is one ``upp.robot.deploy.deploy`` run (``robot=sim``, the scene's own prompt): the
simulated OM-Y's rosbridge server, the real roslibpy client, the safety layer, real-time 10 Hz
control; the simulation judges success. Beside it, the same scenes in PushEnv (floating gripper,
no ROS, not paced; ``scripts/deploy_exported.py``) with the same tick budget, for the gap::

    MUJOCO_GL=egl python scripts/eval_deploy.py --policy cpu_x3 --scene table1/displacement --seeds 0-9 --max-ticks 200

Prints JSON: per episode (success, ticks, goal error, safety interventions) and the success rates
with Wilson 95 % intervals.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import tempfile
import time
from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import open_dict

from upp.cli import CONFIG_DIR
from upp.eval.metrics import wilson_interval
from upp.structured import register


def seed_range(text: str) -> list[int]:
    """``0-9`` or ``3,5,8``."""
    if "-" in text:
        lo, hi = (int(v) for v in text.split("-"))
        return list(range(lo, hi + 1))
    return [int(v) for v in text.split(",")]


def deploy_episode(policy: str, scene: str, seed: int, max_ticks: int, out: Path) -> dict[str, Any]:
    from upp.robot.deploy import deploy

    register()
    GlobalHydra.instance().clear()
    overrides = [
        f"checkpoint={policy}",
        "robot=sim",
        f"robot.server.scene={scene}",
        f"robot.server.seed={seed}",
        "prompt.task=scene",
        f"max_ticks={max_ticks}",
        "progress=false",
        f"dataset_dir={out}/dataset",
        f"run_dir={out}/run_{seed}",
        "video.codec=h264",
    ]
    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose("deploy", overrides=overrides)
    with open_dict(cfg):
        cfg.paths.output_dir = str(out)
    summary = deploy(cfg)
    return {
        "seed": seed,
        "outcome": summary["outcome"],
        "success": bool(summary["sim"]["success"]),
        "ticks": int(summary["ticks"]),
        "goal_error_m": round(summary["sim"]["goal_error_m"], 4),
        "initial_goal_error_m": round(summary["sim"]["initial_goal_error_m"], 4),
        "interventions": {k: v for k, v in summary["safety"].items() if v and k != "ticks"},
        "tick_overruns": summary["tick_overruns"],
        "sim_lag_s": summary["sim_server"]["lag_s"],
        "wall_time_s": summary["wall_time_s"],
    }


def pushenv_episode(policy: str, scene: str, seed: int, max_ticks: int) -> dict[str, Any]:
    path = Path(__file__).with_name("deploy_exported.py")
    spec = importlib.util.spec_from_file_location("deploy_exported", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    r = module.main([policy, "--setting", scene, "--seed", str(seed), "--time-limit", str(max_ticks / 10)])
    return {"seed": seed, "success": r["success"], "ticks": r["ticks"]}


def rate(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    r = wilson_interval(sum(e["success"] for e in episodes), len(episodes))
    return {"successes": r.successes, "episodes": r.n, "wilson95": [round(r.low, 3), round(r.high, 3)]}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policy", default="cpu_x3")
    p.add_argument("--scene", default="table1/displacement")
    p.add_argument("--seeds", default="0-9")
    p.add_argument("--max-ticks", type=int, default=200)
    p.add_argument("--out", default=None, help="a JSON file for the result")
    args = p.parse_args(argv)
    t0 = time.monotonic()
    deployed, floating = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seed_range(args.seeds):
            deployed.append(deploy_episode(args.policy, args.scene, seed, args.max_ticks, Path(tmp)))
            floating.append(pushenv_episode(args.policy, args.scene, seed, args.max_ticks))
            print(json.dumps({"deploy": deployed[-1], "pushenv": floating[-1]}), flush=True)
    result = {
        "policy": args.policy,
        "scene": args.scene,
        "seeds": args.seeds,
        "max_ticks": args.max_ticks,
        "deploy_on_sim_omy": rate(deployed),
        "pushenv_same_ticks": rate(floating),
        "episodes": {"deploy": deployed, "pushenv": floating},
        "wall_time_s": round(time.monotonic() - t0, 1),
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return result


if __name__ == "__main__":
    main()
