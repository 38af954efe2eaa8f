"""``evaluate(cfg)``: a checkpoint or an exported policy on a rollout suite -> JSON + Markdown.

The console entry ``upp-eval`` (``upp.cli.eval_main``) only adds ``@hydra.main``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import multiprocessing
import signal
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig

from upp import validate
from upp.eval.episodes import EpisodeSpec, EvalEnv
from upp.eval.metrics import markdown_table, summarize
from upp.eval.records import EpisodeLog, episode_key
from upp.eval.rollout import RecordFn, make_vector_env, run_episodes
from upp.fileio import atomic_write_text
from upp.procs import die_with_parent, warn_oversubscription
from upp.runtime.guard import GuardConfig, guard_config_dict, total_report
from upp.runtime.loading import LoadedPolicy, load_policy_file

log = logging.getLogger(__name__)


def suite_episodes(
    suite: Mapping[str, Any], prompt_kind: str, videos_per_setting: int, seed_offset: int = 0
) -> list[EpisodeSpec]:
    """The suite's episodes: ``episodes_per_setting`` evaluation seeds for every setting."""
    n = validate.integer("suite.episodes_per_setting", suite["episodes_per_setting"], 1)
    validate.integer("videos_per_setting", videos_per_setting, 0)
    validate.integer("seed_offset", seed_offset, 0)
    return [
        EpisodeSpec(setting, seed_offset + i, prompt_kind, record_video=i < videos_per_setting, group=group)
        for group, setting in suite["settings"].items()
        for i in range(n)
    ]


def make_eval_env(env_config: Any, conditioning: str, video_dir: str | None) -> EvalEnv:
    """One EvalEnv slot over the env ``env_config`` names (module-level so that worker processes can build it)."""
    from upp.sim import make_env
    from upp.sim.experts.goal_image import expert_goal_image

    parent = multiprocessing.parent_process()
    if parent is not None:
        # A worker: Ctrl-C is the parent's to handle (it keeps the finished episodes and closes
        # the workers); a worker that took it too would die mid-step with a traceback of its own.
        # And it ends with its parent, even a SIGKILLed one.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        die_with_parent(parent.pid)
    goal_fn = expert_goal_image if conditioning == "goal_image" else None
    return EvalEnv(
        make_env(env_config), conditioning=conditioning, goal_image_fn=goal_fn, video_dir=video_dir
    )


def env_config_for(env_cfg: DictConfig | Any, image_hw: tuple[int, int]) -> Any:
    """The env config at the policy's image size (cameras scale their intrinsics with it)."""
    config = instantiate(env_cfg) if isinstance(env_cfg, DictConfig) else env_cfg
    return dataclasses.replace(config, image_height_px=int(image_hw[0]), image_width_px=int(image_hw[1]))


def rollout_suite(
    policy: LoadedPolicy,
    env_config: Any,
    episodes: list[EpisodeSpec],
    n_envs: int,
    device: str = "cpu",
    video_dir: str | Path | None = None,
    progress: bool = True,
    noise_seed: int | None = None,
    guard: GuardConfig | None = None,
    on_record: RecordFn | None = None,
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run ``episodes`` and summarize them per suite setting: ``(summary, records)``.

    Every action passes the motion guard (``guard``, default limits when None); ``noise_seed``
    gives each episode its own sampler noise (see :func:`upp.eval.rollout.episode_noise_seed`).
    """
    if not episodes:
        return {}, []
    make_env: Callable[[], EvalEnv] = functools.partial(
        make_eval_env, env_config, policy.conditioning, str(video_dir) if video_dir else None
    )
    envs = make_vector_env(make_env, min(validate.integer("n_envs", n_envs, 1), len(episodes)))
    try:
        controller = policy.controller(envs.num_envs, device, guard if guard is not None else GuardConfig())
        records = run_episodes(
            envs, controller, episodes, policy.goal_keys, progress, noise_seed=noise_seed, on_record=on_record
        )
    except BaseException:
        # Interrupted (Ctrl-C) or failed mid-step, the workers' replies are never read: a plain
        # close would wait for them forever. Terminate them; finished episodes are already on disk.
        envs.close(terminate=True)
        raise
    envs.close()
    return summarize(records, key="group"), records


EVAL_INT_KEYS: dict[str, tuple[int, bool]] = {
    "n_envs": (1, False),
    "videos_per_setting": (0, False),
    "seed_offset": (0, False),
    "noise_seed": (0, False),
    "torch_threads": (0, True),
    "num_inference_steps": (1, True),
    "n_action_steps": (1, True),
    "candidates": (1, True),
}
"""Integer keys of ``conf/eval.yaml``: (smallest value, whether null is allowed)."""


def check_eval_config(cfg: Mapping[str, Any]) -> None:
    """Typed checks of ``conf/eval.yaml`` before anything is loaded; errors name the key."""
    for key, (minimum, nullable) in EVAL_INT_KEYS.items():
        value = cfg.get(key)
        if not (nullable and value is None):
            validate.integer(key, value, minimum)
    if cfg.get("cfg_scale") is not None:
        validate.number("cfg_scale", cfg.get("cfg_scale"))
    validate.integer("suite.episodes_per_setting", cfg["suite"]["episodes_per_setting"], 1)


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate ``cfg.checkpoint`` on ``cfg.suite``; writes eval_<suite>.json/.md to the run dir.

    Each finished episode is appended to ``episodes_<suite>.jsonl`` as it ends; the same command on
    the same ``output_dir`` (``hydra.run.dir=...``) runs only the missing episodes. Ctrl-C writes
    the summary of what finished (``complete: false``) and exits with status 130.
    """
    check_eval_config(cfg)
    from upp.sim.env import ENV_VERSION

    t0 = time.time()
    # The policy process waits while the envs step (and they wait for it), so it is not counted:
    # the default n_envs=2 on 2 cores is the measured sweet spot, n_envs above the cores is not.
    warn_oversubscription("n_envs", int(cfg.n_envs))
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg.torch_threads))
    policy = load_policy_file(
        cfg.checkpoint,
        cfg.device,
        cfg.use_ema,
        cfg.cfg_scale,
        cfg.num_inference_steps,
        cfg.get("n_action_steps"),
        cfg.get("candidates"),
    )
    # Each episode draws its sampler noise from a seed of (noise_seed, episode): a checkpoint and
    # its exported file, and any n_envs, evaluate to the same episodes.
    noise_seed = int(cfg.get("noise_seed", 0))
    torch.manual_seed(noise_seed)
    guard = instantiate(cfg.guard) if cfg.get("guard") is not None else GuardConfig()
    env_config = env_config_for(cfg.env, policy.image_hw)
    episodes = suite_episodes(cfg.suite, cfg.prompt_kind, cfg.videos_per_setting, cfg.seed_offset)
    out = Path(cfg.output_dir)
    name = cfg.suite.name
    header = {
        "suite": name,
        "env_version": ENV_VERSION,
        "policy_sha256": policy.describe.get("file_sha256"),
        "prompt_kind": cfg.prompt_kind,
        "seed_offset": int(cfg.seed_offset),
        "noise_seed": noise_seed,
        "cfg_scale": policy.describe.get("cfg_scale"),
        "num_inference_steps": policy.describe.get("num_inference_steps"),
        "n_action_steps": policy.n_action_steps,
        "candidates": policy.candidates,
        "guard": guard_config_dict(guard),
        "env": dataclasses.asdict(env_config),  # a resume with other env settings would mix two
    }
    store = EpisodeLog(out / f"episodes_{name}.jsonl", header)
    todo = [e for e in episodes if episode_key(dataclasses.asdict(e)) not in store.records]
    if len(todo) < len(episodes):
        log.info(
            "resuming %s: %d of %d episodes already done",
            store.path,
            len(episodes) - len(todo),
            len(episodes),
        )
    interrupted = False
    try:
        rollout_suite(
            policy,
            env_config,
            todo,
            cfg.n_envs,
            cfg.device,
            video_dir=out / "videos",
            noise_seed=noise_seed,
            guard=guard,
            on_record=lambda _i, record: store.add(record),
        )
    except KeyboardInterrupt:
        interrupted = True
    records = [
        store.records[k] for k in (episode_key(dataclasses.asdict(e)) for e in episodes) if k in store.records
    ]
    summary = summarize(records, key="group")
    result = {
        "suite": name,
        "checkpoint": str(cfg.checkpoint),
        "prompt_kind": cfg.prompt_kind,
        "noise_seed": noise_seed,
        "env_version": ENV_VERSION,
        "policy": policy.describe,
        "complete": len(records) == len(episodes),
        "episodes_planned": len(episodes),
        "summary": summary,
        "guard": {"config": header["guard"], "counts": total_report([r.get("guard", {}) for r in records])},
        "episodes": records,
        "wall_time_s": time.time() - t0,
    }
    title = f"{name} ({cfg.prompt_kind} prompts) — {Path(cfg.checkpoint).name}"
    if not result["complete"]:
        title += f" — {len(records)} of {len(episodes)} episodes"
    table = markdown_table(summary, title)
    atomic_write_text(out / f"eval_{name}.json", json.dumps(result, indent=2, default=str))
    atomic_write_text(out / f"eval_{name}.md", table)
    print(table)
    log.info("wrote %s", out / f"eval_{name}.json")
    if interrupted:
        print(
            f"upp-eval: interrupted; {len(records)} of {len(episodes)} episodes kept in {store.path} "
            f"(run the same command with hydra.run.dir={out} to finish)",
            file=sys.stderr,
        )
        raise SystemExit(130)
    return result
