"""Benchmark the scripted experts and the demonstration collection; prints JSON.

Experts: success rate (with a 95% Wilson interval), mean episode length and motion figures per
skill over ``--scenes`` seeded scenes of each skill's training distribution (physics only, no
rendering). Collection: episodes per minute of ``upp.collect.collect.collect`` (rendering, encoding,
writing) on a small run, and the disk size and time of the paper-size dataset extrapolated from it.

    python scripts/bench_experts.py                      # 200 scenes per skill, 2 workers
    python scripts/bench_experts.py --scenes 20 --collect-episodes 3
    python scripts/bench_experts.py --seed-offset 50000 --collect-episodes 0   # held out (no rule tuned on them)
    python scripts/bench_experts.py --collect-episodes 0 --per-seed before.jsonl   # per-episode record

``--per-seed FILE`` writes one JSON line per episode (task, seed, success, failure, length,
path_length_m, others_moved_m, replans; floats exact), so two runs can be compared episode by episode
(a behaviour-preserving refactor of the experts must leave every line unchanged).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import multiprocessing as mp
import os
import sys
import tempfile
import time
from pathlib import Path

from tqdm import tqdm

from upp.eval.metrics import wilson_interval

REPO = Path(__file__).resolve().parent.parent
PAPER_EPISODES = {"displacement": 200, "grouping": 200, "singulation": 150}
SCENES = {
    "displacement": "train/displacement",
    "grouping": "train/grouping",
    "singulation": "train/singulation",
}

_ENVS: dict = {}
_CONFIG = None
"""The worker's expert config (None: the defaults), made once per worker from ``--set``."""


def expert_config(overrides: tuple[str, ...]):
    """``ExpertConfig`` from the ``expert`` Hydra group with ``overrides`` (``grouping.turn_enter_rad=0.6``
    is ``expert.grouping.turn_enter_rad=0.6`` there): Hydra's typed schema and the config's own checks."""
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    from upp.cli import CONFIG_DIR

    with initialize_config_dir(config_dir=CONFIG_DIR, version_base="1.3"):
        cfg = compose("collect", overrides=[f"expert.{o}" for o in overrides])
    return instantiate(cfg.expert)


def _init_worker(overrides: tuple[str, ...]) -> None:
    global _CONFIG
    _CONFIG = expert_config(overrides) if overrides else None


HELD_OUT_SEED_OFFSET = 10_000
"""First seed of the held-out range: training-distribution scenes no expert rule was tuned on (the
rules were tuned on seeds 0-199; collections use offsets 0-3,999)."""


def _episode(task: str, seed: int) -> dict:
    from upp.sim.config import EnvConfig
    from upp.sim.env import PushEnv
    from upp.sim.experts.rollout import run_expert_episode

    if task not in _ENVS:
        _ENVS[task] = PushEnv(EnvConfig(scene=SCENES[task]))
    ep = run_expert_episode(_ENVS[task], seed, config=_CONFIG, record=False)
    return {
        "seed": seed,
        "success": ep.success,
        "failure": ep.failure,
        "length": ep.length,
        "others_moved_m": ep.others_moved_m,
        "path_length_m": ep.path_length_m,
        "max_speed_m_s": ep.max_speed_m_s,
        "replans": sum(ep.stats.replans.values()),
    }


PER_SEED_KEYS = ("success", "failure", "length", "path_length_m", "others_moved_m", "replans")


def write_per_seed(path: Path, jobs: list[tuple[str, int]], results: list[dict]) -> None:
    """One JSON line per episode; ``json`` writes floats by ``repr``, so they round-trip exactly."""
    with open(path, "w") as f:
        for (task, seed), r in zip(jobs, results, strict=True):
            f.write(json.dumps({"task": task, "seed": seed, **{k: r[k] for k in PER_SEED_KEYS}}) + "\n")


def bench_experts(
    scenes: int,
    workers: int,
    fps: float = 10.0,
    seed_offset: int = 0,
    tasks: tuple[str, ...] = tuple(SCENES),
    per_seed: Path | None = None,
    overrides: tuple[str, ...] = (),
) -> dict:
    jobs = [(task, seed) for task in tasks for seed in range(seed_offset, seed_offset + scenes)]
    ctx = mp.get_context("spawn")
    t0 = time.perf_counter()
    with cf.ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_init_worker, initargs=(overrides,)
    ) as pool:
        episodes = pool.map(_episode, *zip(*jobs, strict=True), chunksize=4)
        results = list(tqdm(episodes, total=len(jobs), desc="expert episodes", unit="ep", file=sys.stderr))
    wall = time.perf_counter() - t0
    if per_seed is not None:
        write_per_seed(per_seed, jobs, results)
    out: dict = {}
    for task in tasks:
        rs = [r for (t, _), r in zip(jobs, results, strict=True) if t == task]
        ok = [r for r in rs if r["success"]]
        k, n = len(ok), len(rs)
        rate = wilson_interval(k, n)
        mean = lambda xs: float(sum(xs) / len(xs)) if xs else float("nan")  # noqa: E731
        out[task] = {
            "scenes": n,
            "success_rate": k / n,
            "success_ci95": [round(rate.low, 3), round(rate.high, 3)],
            "mean_length_ticks_successful": mean([r["length"] for r in ok]),
            "mean_length_s_successful": mean([r["length"] / fps for r in ok]),
            "mean_length_ticks_all": mean([r["length"] for r in rs]),
            "others_moved_over_1cm_rate": mean([float(r["others_moved_m"] > 0.01) for r in ok]),
            "mean_path_length_m": mean([r["path_length_m"] for r in ok]),
            "max_ee_speed_m_s": max((r["max_speed_m_s"] for r in rs), default=float("nan")),
            "mean_replans": mean([r["replans"] for r in ok]),
            "failed_seeds": [r["seed"] for r in rs if not r["success"]],
            "failures": {r["seed"]: r["failure"] for r in rs if not r["success"]},
        }
    out["wall_time_s"] = wall
    return out


def bench_collection(episodes: int, workers: int, codec: str) -> dict:
    sys.path.insert(0, str(REPO))
    from tests.hydra_utils import compose_config
    from upp.collect.collect import collect

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "ds"
        overrides = [
            f"output_dir={root}",
            "collect=tiny",
            f"workers={workers}",
            f"video.codec={codec}",
            "progress=false",
            *(f"collect.episodes.{t}={episodes}" for t in SCENES),
        ]
        summary = collect(compose_config("collect", overrides, output_dir=Path(tmp) / "run"))
    kept = sum(summary["kept"].values())
    return {
        "episodes": kept,
        "frames": summary["frames"],
        "workers": workers,
        "codec": codec,
        "wall_time_s": summary["wall_time_s"],
        "episodes_per_min": summary["episodes_per_min"],
        "rejected": summary["rejected"],
        "size_mb": summary["size_mb"],
        "mb_per_episode": summary["size_mb"] / max(kept, 1),
    }


def paper_estimate(experts: dict, collection: dict) -> dict:
    """Size and time of the paper-size dataset, extrapolated per frame from the collection run,
    with each skill's mean successful episode length from the expert benchmark."""
    frames = sum(n * experts[t]["mean_length_ticks_successful"] for t, n in PAPER_EPISODES.items())
    per_frame_mb = collection["size_mb"] / collection["frames"]
    per_frame_s = collection["wall_time_s"] / collection["frames"]  # rejected attempts included
    return {
        "episodes": sum(PAPER_EPISODES.values()),
        "frames": round(frames),
        "size_mb": per_frame_mb * frames,
        "time_min": per_frame_s * frames / 60.0,
        "note": f"extrapolated per frame from a {collection['episodes']}-episode collection run "
        f"({collection['workers']} workers, {collection['codec']})",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", type=int, default=200, help="seeded training scenes per skill")
    ap.add_argument(
        "--seed-offset",
        type=int,
        default=0,
        help="first scene seed: 0 = the 200 scenes the experts were tuned on; "
        f"{HELD_OUT_SEED_OFFSET} = held-out scenes of the same distribution no rule was tuned on",
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="expert config overrides, dotted as in Hydra's expert group (grouping.turn_enter_rad=0.6)",
    )
    ap.add_argument("--tasks", nargs="+", default=list(SCENES), choices=list(SCENES), help="skills to run")
    ap.add_argument(
        "--collect-episodes",
        type=int,
        default=5,
        help="episodes per skill for the collection timing (0: skip)",
    )
    ap.add_argument("--codec", default="libsvtav1", choices=["libsvtav1", "h264"])
    ap.add_argument(
        "--per-seed",
        type=Path,
        default=None,
        metavar="FILE",
        help="write one JSON line per episode (task, seed, success, failure, length, path_length_m, ...)",
    )
    args = ap.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    report = {
        "seed_offset": args.seed_offset,
        "expert_overrides": list(args.set),
        "experts": bench_experts(
            args.scenes,
            args.workers,
            seed_offset=args.seed_offset,
            tasks=tuple(args.tasks),
            per_seed=args.per_seed,
            overrides=tuple(args.set),
        ),
    }
    if args.collect_episodes > 0 and set(args.tasks) == set(SCENES):
        report["collection"] = bench_collection(args.collect_episodes, args.workers, args.codec)
        report["paper_dataset_estimate"] = paper_estimate(report["experts"], report["collection"])
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
