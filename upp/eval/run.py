"""``evaluate(cfg)``: a checkpoint or an exported policy on a rollout suite -> JSON + Markdown.

The console entry ``upp-eval`` (``upp.cli.eval_main``) only adds ``@hydra.main``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import logging
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig

from upp import keys
from upp.eval.agent import ChunkFn, PolicyAgent
from upp.eval.episodes import EpisodeSpec, EvalEnv
from upp.eval.metrics import markdown_table, summarize
from upp.eval.rollout import make_vector_env, run_episodes
from upp.fileio import atomic_write_text
from upp.procs import warn_oversubscription

log = logging.getLogger(__name__)


@dataclasses.dataclass
class LoadedPolicy:
    """What the rollout needs from a policy, whichever file it came from."""

    chunk_fn: ChunkFn
    conditioning: str
    n_obs_steps: int
    n_action_steps: int
    horizon: int
    image_hw: tuple[int, int]
    describe: dict[str, Any]
    observation_keys: tuple[str, ...]
    goal_keys: tuple[str, ...]

    @classmethod
    def from_policy(
        cls, policy: Any, image_hw: tuple[int, int], describe: dict[str, Any] | None = None
    ) -> LoadedPolicy:
        """Wrap an eager ``upp.policy.Policy`` (already in the mode it should run in)."""
        return cls(
            chunk_fn=policy.predict_chunk,
            conditioning=policy.conditioning,
            n_obs_steps=policy.n_obs_steps,
            n_action_steps=policy.n_action_steps,
            horizon=policy.horizon,
            image_hw=(int(image_hw[0]), int(image_hw[1])),
            describe=policy.describe() if describe is None else describe,
            observation_keys=tuple(policy.observation_keys),
            goal_keys=tuple(policy.goal_keys),
        )


def load_for_eval(
    path: str | Path,
    device: str = "cpu",
    use_ema: bool = True,
    cfg_scale: float | None = None,
    num_inference_steps: int | None = None,
    n_action_steps: int | None = None,
) -> LoadedPolicy:
    """A ``.ckpt`` from upp-train (eager policy) or a ``.pt`` from upp-export (TorchScript).

    ``cfg_scale``, ``num_inference_steps`` and ``n_action_steps`` (T_exec) override the trained values;
    None keeps them. T_exec is a rollout setting, so it can also be changed for an exported file.
    """
    if n_action_steps is not None and int(n_action_steps) < 1:
        raise ValueError(f"n_action_steps (T_exec) must be >= 1, got {n_action_steps}")
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {str(path)!r} does not exist")
    from upp.checkpoint import file_sha256

    sha256 = file_sha256(path)  # identifies the file in the eval JSON (check it against the model card)
    if path.suffix == ".ckpt":
        from upp.checkpoint import load_policy

        policy, run_cfg = load_policy(path, use_ema=use_ema, map_location=device)
        if cfg_scale is not None:
            policy.cfg_scale = float(cfg_scale)
        if num_inference_steps is not None:
            policy.num_inference_steps = int(num_inference_steps)
        shape = run_cfg["shape"]
        describe = {
            **policy.describe(),
            "tasks": run_cfg.get("data", {}).get("tasks", "all"),
            "seed": run_cfg.get("seed"),
            "file_sha256": sha256,
        }
        loaded = LoadedPolicy.from_policy(policy, (shape["image_height"], shape["image_width"]), describe)
        return _with_t_exec(loaded, n_action_steps)
    if cfg_scale is not None or num_inference_steps is not None:
        raise ValueError(
            "cfg_scale / num_inference_steps are fixed inside an exported file; re-export to change them"
        )
    from upp.export import exported_chunk_fn, load_exported

    module, meta = load_exported(path, device=device)
    if not meta.get("image_shape"):
        raise ValueError(f"{str(path)!r} records no image_shape; re-export it with this version of upp")
    names = [n for n in meta["inputs"] if n != "noise"]
    goal_keys = tuple(n for n in names if n in (keys.GOAL, keys.GOAL_IMAGE))
    loaded = LoadedPolicy(
        chunk_fn=exported_chunk_fn(module, meta),
        conditioning=meta["conditioning"],
        n_obs_steps=int(meta["n_obs_steps"]),
        n_action_steps=int(meta["n_action_steps"]),
        horizon=int(meta["output"]["shape"][1]),
        image_hw=tuple(int(v) for v in meta["image_shape"]),
        describe={**meta, "file_sha256": sha256},
        observation_keys=tuple(n for n in names if n not in goal_keys),
        goal_keys=goal_keys,
    )
    return _with_t_exec(loaded, n_action_steps)


def _with_t_exec(policy: LoadedPolicy, n_action_steps: int | None) -> LoadedPolicy:
    """``policy`` executing ``n_action_steps`` actions per chunk (None: as trained)."""
    if n_action_steps is None:
        return policy
    if int(n_action_steps) > policy.horizon:
        raise ValueError(
            f"n_action_steps (T_exec) {n_action_steps} exceeds the chunk length T_pred={policy.horizon}"
        )
    policy = dataclasses.replace(policy, n_action_steps=int(n_action_steps))
    policy.describe = {**policy.describe, "n_action_steps": int(n_action_steps)}
    return policy


def suite_episodes(
    suite: Mapping[str, Any], prompt_kind: str, videos_per_setting: int, seed_offset: int = 0
) -> list[EpisodeSpec]:
    """The suite's episodes: ``episodes_per_setting`` evaluation seeds for every setting."""
    n = int(suite["episodes_per_setting"])
    if n <= 0:
        raise ValueError(f"suite {suite.get('name')!r}: episodes_per_setting must be positive, got {n}")
    return [
        EpisodeSpec(setting, seed_offset + i, prompt_kind, record_video=i < videos_per_setting, group=group)
        for group, setting in suite["settings"].items()
        for i in range(n)
    ]


def make_eval_env(env_config: Any, conditioning: str, video_dir: str | None) -> EvalEnv:
    """One EvalEnv slot (module-level so that worker processes can build it)."""
    from upp.eval.goal_image import expert_goal_image
    from upp.sim.env import PushEnv

    goal_fn = expert_goal_image if conditioning == "goal_image" else None
    return EvalEnv(PushEnv(env_config), conditioning=conditioning, goal_image_fn=goal_fn, video_dir=video_dir)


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
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run ``episodes`` and summarize them per suite setting: ``(summary, records)``."""
    make_env: Callable[[], EvalEnv] = functools.partial(
        make_eval_env, env_config, policy.conditioning, str(video_dir) if video_dir else None
    )
    n_envs = max(1, min(n_envs, len(episodes)))
    envs = make_vector_env(make_env, n_envs)
    try:
        agent = PolicyAgent(
            policy.chunk_fn,
            n_envs,
            policy.n_obs_steps,
            policy.n_action_steps,
            device,
            policy.observation_keys,
        )
        records = run_episodes(envs, agent, episodes, policy.goal_keys, progress=progress)
    finally:
        envs.close()
    return summarize(records, key="group"), records


def evaluate(cfg: DictConfig) -> dict[str, Any]:
    """Evaluate ``cfg.checkpoint`` on ``cfg.suite``; writes eval_<suite>.json/.md to the run dir."""
    t0 = time.time()
    warn_oversubscription("n_envs", int(cfg.n_envs), extra=1 if int(cfg.n_envs) > 1 else 0)  # + the policy
    if cfg.get("torch_threads"):
        torch.set_num_threads(int(cfg.torch_threads))
    policy = load_for_eval(
        cfg.checkpoint,
        cfg.device,
        cfg.use_ema,
        cfg.cfg_scale,
        cfg.num_inference_steps,
        cfg.get("n_action_steps"),
    )
    # The sampler's noise comes from torch's global generator; seeding it here, after loading
    # (building a policy from a checkpoint draws its random init first, loading a TorchScript file
    # does not), makes a checkpoint and its exported file draw the same noise: the same episodes.
    noise_seed = int(cfg.get("noise_seed", 0))
    torch.manual_seed(noise_seed)
    env_config = env_config_for(cfg.env, policy.image_hw)
    episodes = suite_episodes(cfg.suite, cfg.prompt_kind, cfg.videos_per_setting, cfg.seed_offset)
    out = Path(cfg.output_dir)
    summary, records = rollout_suite(
        policy, env_config, episodes, cfg.n_envs, cfg.device, video_dir=out / "videos"
    )
    result = {
        "suite": cfg.suite.name,
        "checkpoint": str(cfg.checkpoint),
        "prompt_kind": cfg.prompt_kind,
        "noise_seed": noise_seed,
        "policy": policy.describe,
        "summary": summary,
        "episodes": records,
        "wall_time_s": time.time() - t0,
    }
    title = f"{cfg.suite.name} ({cfg.prompt_kind} prompts) — {Path(cfg.checkpoint).name}"
    table = markdown_table(summary, title)
    atomic_write_text(out / f"eval_{cfg.suite.name}.json", json.dumps(result, indent=2, default=str))
    atomic_write_text(out / f"eval_{cfg.suite.name}.md", table)
    print(table)
    log.info("wrote %s", out / f"eval_{cfg.suite.name}.json")
    return result
