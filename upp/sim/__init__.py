"""MuJoCo planar-pushing simulator: ``PushEnv`` with table and wrist cameras, the paper's oracles,
goal predicates, prompt and scene samplers, scripted experts (``upp.sim.experts``).

Names are imported on first use, so that ``upp.sim.config`` or ``upp.sim.spec`` load without
MuJoCo. Reference: docs/simulator.md; conventions: docs/conventions.md.
"""

from __future__ import annotations

import importlib
from typing import Any

_SOURCES: dict[str, str] = {
    "CameraConfig": "upp.camera",
    "Intrinsics": "upp.camera",
    "PinholeCamera": "upp.camera",
    "world_camera": "upp.camera",
    "EnvConfig": "upp.sim.config",
    "GoalThresholds": "upp.sim.config",
    "GripperConfig": "upp.sim.config",
    "PromptSamplerConfig": "upp.sim.config",
    "RenderConfig": "upp.sim.config",
    "wrist_camera_config": "upp.sim.config",
    "ENV_ID": "upp.sim.env",
    "ENV_VERSION": "upp.sim.env",
    "PushEnv": "upp.sim.env",
    "wrap_angle": "upp.sim.geometry",
    "yaw_diff_mod_pi": "upp.sim.geometry",
    "yaw_quat": "upp.sim.geometry",
    "obj_oracle": "upp.sim.oracles",
    "pos_oracle": "upp.sim.oracles",
    "ERROR_KEYS": "upp.sim.predicates",
    "GoalResult": "upp.sim.predicates",
    "ObjectState": "upp.sim.predicates",
    "evaluate_goal": "upp.sim.predicates",
    "PromptSampler": "upp.sim.prompts",
    "resolve_prompt": "upp.sim.prompts",
    "MIXTURES": "upp.sim.scenes",
    "SCENE_PRESETS": "upp.sim.scenes",
    "MixtureSampler": "upp.sim.scenes",
    "ObjectDistribution": "upp.sim.scenes",
    "SceneSampler": "upp.sim.scenes",
    "SceneSetting": "upp.sim.scenes",
    "preset_names": "upp.sim.scenes",
    "scene_sampler": "upp.sim.scenes",
    "BLOCK_SIZE_M": "upp.sim.spec",
    "UNSEEN_BLOCK_SIZE_M": "upp.sim.spec",
    "ObjectSpec": "upp.sim.spec",
    "SceneSpec": "upp.sim.spec",
    "TaskSpec": "upp.sim.spec",
}

__all__ = sorted([*_SOURCES, "make_env"])


def make_env(config: Any, **kwargs: Any) -> Any:
    """The env that ``config`` names (``type(config).ENV_ENTRY_POINT``, "module:Class"): a PushEnv
    for an ``EnvConfig``, the arm env for an ``upp.arm.config.ArmEnvConfig``."""
    entry = getattr(type(config), "ENV_ENTRY_POINT", None)
    if not isinstance(entry, str) or ":" not in entry:
        raise ValueError(f"make_env needs an EnvConfig (or a subclass), got {type(config).__name__}")
    module, name = entry.split(":")
    return getattr(importlib.import_module(module), name)(config, **kwargs)


def __getattr__(name: str) -> Any:
    if name not in _SOURCES:
        raise AttributeError(f"module 'upp.sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(_SOURCES[name]), name)
    globals()[name] = value
    return value
