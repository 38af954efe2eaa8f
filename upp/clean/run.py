"""``upp-clean``: table-cleaning trials per condition of a suite, written as JSON + Markdown.

Each condition (planner, open or closed loop, grasp-only or not) runs ``suite.trials`` episodes on
the seeds ``seed_offset ...``; every finished episode is appended to
``episodes_<condition>.jsonl`` (:class:`upp.eval.records.EpisodeLog`: a rerun on the same
``output_dir`` runs only the missing ones), and ``clean_<suite>.json`` / ``.md`` hold the figures
(:mod:`upp.clean.report`). Videos: ``videos/<condition>_seed<k>.mp4``.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from upp.clean.env import CleanEnv
from upp.clean.episode import CleaningEpisode, EpisodeConfig
from upp.clean.planners import OraclePlanner, Planner, RuleCosts, VLMLikePlanner
from upp.clean.primitives import ExpertPusher, Pusher
from upp.clean.report import markdown, summarize
from upp.clean.vlm import VLMConfig, VLMPlanner
from upp.eval.records import EpisodeLog
from upp.fileio import atomic_write_text
from upp.runtime.guard import GuardConfig
from upp.runtime.loading import load_policy_file

log = logging.getLogger(__name__)
PLANNERS = ("oracle", "vlm_like", "vlm")


def make_planner(name: str, vlm: VLMConfig, costs: RuleCosts | None = None) -> Planner:
    """``oracle``, ``vlm_like``, or ``vlm`` (the oracle when no server is configured: a warning);
    ``costs``: the rule-based planners' (and the VLM's fallback's) costs, default ``RuleCosts()``."""
    costs = costs or RuleCosts()
    if name == "oracle":
        return OraclePlanner(costs)
    if name == "vlm_like":
        return VLMLikePlanner(costs)
    if name == "vlm":
        if not vlm.resolved().base_url:
            log.warning(
                "no VLM server configured (vlm.base_url / UPP_VLM_BASE_URL): planning with the oracle"
            )
            return OraclePlanner(costs)
        return VLMPlanner(vlm, fallback=OraclePlanner(costs))
    raise ValueError(f"planner must be one of {list(PLANNERS)}, got {name!r}")


def _conditions(suite: DictConfig) -> dict[str, dict[str, Any]]:
    conds = OmegaConf.to_container(suite.conditions, resolve=True)
    chosen = list(suite.only) if suite.get("only") else list(suite.get("default") or conds)
    unknown = [c for c in chosen if c not in conds]
    if unknown:
        raise ValueError(f"suite.only names unknown conditions {unknown}; the suite has {sorted(conds)}")
    return {c: conds[c] for c in chosen}


def run_cleaning(cfg: DictConfig) -> dict[str, Any]:
    """Run the suite's conditions; returns the summary (also written to ``output_dir``)."""
    torch.set_num_threads(int(cfg.torch_threads))
    suite = cfg.suite
    trials = int(suite.trials)
    if trials < 1:
        raise ValueError(f"suite.trials must be >= 1, got {trials}")
    conditions = _conditions(suite)
    out = Path(cfg.output_dir)
    env_config = instantiate(cfg.env)
    guard = instantiate(cfg.guard) if cfg.get("guard") is not None else GuardConfig()
    vlm = VLMConfig(**OmegaConf.to_container(cfg.vlm, resolve=True))
    # The policy loads before the first render: importing torchvision once an EGL context exists
    # crashed the process here (a segmentation fault in the import).
    needs_policy = any(
        not c["grasp_only"] and c.get("pusher", "policy") == "policy" for c in conditions.values()
    )
    policy = load_policy_file(cfg.policy, device=cfg.device) if needs_policy else None
    env = CleanEnv(env_config)
    records: list[dict[str, Any]] = []
    try:
        for name, cond in conditions.items():
            ep_cfg = EpisodeConfig(
                loop=cond["loop"], grasp_only=bool(cond["grasp_only"]), **OmegaConf.to_container(cfg.episode)
            )
            pusher = None
            if not ep_cfg.grasp_only:
                kind = cond.get("pusher", "policy")
                if kind not in ("policy", "expert"):
                    raise ValueError(f"condition {name}: pusher must be 'policy' or 'expert', got {kind!r}")
                pusher = (
                    Pusher(policy, guard, noise_seed=int(cfg.noise_seed))
                    if kind == "policy"
                    else ExpertPusher(int(cfg.noise_seed))
                )
            # A pair counts as ready (one grasp) by the same predicate a Group stops at.
            planner = make_planner(cond["planner"], vlm, RuleCosts.for_predicate(env_config.thresholds))
            header = {
                "suite": suite.name,
                "condition": name,
                **cond,
                "policy": None
                if policy is None or ep_cfg.grasp_only or cond.get("pusher", "policy") != "policy"
                else policy.describe.get("file_sha256"),
                "episode": OmegaConf.to_container(cfg.episode),
                "noise_seed": int(cfg.noise_seed),
            }
            log_file = EpisodeLog(out / f"episodes_{name}.jsonl", header)
            runner = CleaningEpisode(env, planner, pusher, ep_cfg)
            for k in range(trials):
                seed = int(suite.seed_offset) + k
                key = ("cleaning", seed, cond["planner"], name)
                if key in log_file.records:
                    records.append(log_file.records[key])
                    continue
                video = (
                    str(out / "videos" / f"{name}_seed{seed}.mp4")
                    if k < int(cfg.videos_per_condition)
                    else None
                )
                rec = runner.run(seed, video)
                rec.update(setting="cleaning", prompt_kind=cond["planner"], group=name)
                log_file.add(rec)
                records.append(rec)
                log.info(
                    "%s seed %d: %s, %d/%d delivered, %d grasps, %d pushes, %.1f s",
                    name,
                    seed,
                    "done" if rec["success"] else rec["failure"],
                    rec["delivered"],
                    rec["n_objects"],
                    rec["grasp_attempts"],
                    rec["pushes"],
                    rec["wall_s"],
                )
                print(
                    f"[{name}] {k + 1}/{trials} seed {seed}: delivered {rec['delivered']}/{rec['n_objects']}",
                    flush=True,
                )
    finally:
        env.close()
    summary = summarize(records)
    result = {
        "suite": suite.name,
        "trials": trials,
        "seed_offset": int(suite.seed_offset),
        "conditions": summary,
    }
    text = json.dumps(
        result, indent=2, default=lambda v: None if isinstance(v, float) and math.isnan(v) else str(v)
    )
    atomic_write_text(out / f"clean_{suite.name}.json", text)
    atomic_write_text(
        out / f"clean_{suite.name}.md", markdown(summary, f"Table cleaning, suite {suite.name}")
    )
    print(markdown(summary, f"Table cleaning, suite {suite.name}"))
    return result
