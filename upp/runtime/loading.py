"""Loading a policy for closed-loop use, whichever file it came from.

``load_policy_file`` takes a ``.ckpt`` written by upp-train (rebuilt as an eager policy, weights-only,
see :mod:`upp.checkpoint`) or a ``.pt`` written by upp-export (TorchScript: a program, load only
files you trust) and returns a :class:`LoadedPolicy`: the chunk sampler and the few numbers a
:class:`~upp.runtime.controller.RecedingHorizonController` needs, plus a description (with the
file's sha256) for logs and result files. A value that is no existing path may name a shipped
policy (``cpu_x3``, ``cpu_x3.pt``: :mod:`upp.weights`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from upp import keys, validate
from upp.fileio import file_sha256
from upp.runtime.controller import ChunkFn, RecedingHorizonController
from upp.runtime.guard import GuardConfig
from upp.weights import resolve_policy_path, shipped_name_of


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
    candidates: int = 1
    """Chunks drawn per prediction, the most coherent kept (``RecedingHorizonController``; 1: off)."""
    episode_keys: tuple[str, ...] = ()
    """Per-episode entries the policy reads (``Policy.episode_keys``; the controller keeps them)."""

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
            episode_keys=tuple(policy.episode_keys),
        )

    def controller(
        self, n_slots: int = 1, device: torch.device | str = "cpu", guard: GuardConfig | None = None
    ) -> RecedingHorizonController:
        """A receding-horizon controller over this policy for ``n_slots`` command streams."""
        return RecedingHorizonController(
            self.chunk_fn,
            n_slots,
            self.n_obs_steps,
            self.n_action_steps,
            self.horizon,
            self.observation_keys,
            device,
            guard,
            self.candidates,
            self.episode_keys,
        )


def load_policy_file(
    path: str | Path,
    device: str = "cpu",
    use_ema: bool = True,
    cfg_scale: float | None = None,
    num_inference_steps: int | None = None,
    n_action_steps: int | None = None,
    candidates: int | None = None,
) -> LoadedPolicy:
    """A ``.ckpt`` from upp-train (eager policy) or a ``.pt`` from upp-export (TorchScript), or a
    shipped policy's name (``NAME``: its checkpoint, ``NAME.pt``: its export; an existing path wins).

    ``cfg_scale``, ``num_inference_steps`` and ``n_action_steps`` (T_exec) override the trained values;
    None keeps them. T_exec is a rollout setting, so it can also be changed for an exported file.
    ``candidates`` (None: 1) is one too: the chunks drawn per prediction, the most coherent kept.
    """
    candidates = 1 if candidates is None else validate.integer("candidates", candidates, 1)
    loaded = _load(path, device, use_ema, cfg_scale, num_inference_steps, n_action_steps)
    return dataclasses.replace(loaded, candidates=candidates)


def _load(
    path: str | Path,
    device: str,
    use_ema: bool,
    cfg_scale: float | None,
    num_inference_steps: int | None,
    n_action_steps: int | None,
) -> LoadedPolicy:
    if n_action_steps is not None and int(n_action_steps) < 1:
        raise ValueError(f"n_action_steps (T_exec) must be >= 1, got {n_action_steps}")
    path = resolve_policy_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"policy file {str(path)!r} does not exist")

    sha256 = file_sha256(path)  # identifies the file in the eval JSON (check it against the model card)
    shipped = shipped_name_of(path)
    source = {"shipped": shipped} if shipped else {}  # the short name it was loaded by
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
            **source,
        }
        loaded = LoadedPolicy.from_policy(policy, (shape["image_height"], shape["image_width"]), describe)
        return with_t_exec(loaded, n_action_steps)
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
    episode_keys = tuple(n for n in names if n in keys.EPISODE_START_SOURCES)
    loaded = LoadedPolicy(
        chunk_fn=exported_chunk_fn(module, meta),
        conditioning=meta["conditioning"],
        n_obs_steps=int(meta["n_obs_steps"]),
        n_action_steps=int(meta["n_action_steps"]),
        horizon=int(meta["output"]["shape"][1]),
        image_hw=tuple(int(v) for v in meta["image_shape"]),
        describe={**meta, "file_sha256": sha256, **source},
        observation_keys=tuple(n for n in names if n not in (*goal_keys, *episode_keys)),
        goal_keys=goal_keys,
        episode_keys=episode_keys,
    )
    return with_t_exec(loaded, n_action_steps)


def with_t_exec(policy: LoadedPolicy, n_action_steps: int | None) -> LoadedPolicy:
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
