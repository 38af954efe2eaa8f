"""Run an expert in ``PushEnv`` for one scene and return the episode (observation before each
action, as LeRobot records), its outcome and quality figures."""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from upp import keys
from upp.keys import env_state_vector
from upp.prompt import Prompt
from upp.sim.experts import ExpertConfig, make_expert
from upp.sim.experts.base import ExpertStats
from upp.sim.experts.state import PlanarState, ee_yaw_from_quat
from upp.sim.spec import SceneSpec


def planar_state(env, ee_pose: np.ndarray, object_poses: np.ndarray) -> PlanarState:
    """The expert's view of ``env``: object poses, footprint half extents and the EE pose (7,)."""
    half = np.array([[0.5 * o.size_m[0], 0.5 * o.size_m[1]] for o in env.scene.objects])
    return PlanarState(object_poses, half, np.asarray(ee_pose[:2]), ee_yaw_from_quat(ee_pose[3:7]))


def expert_rng(scene_seed: int, task: str) -> np.random.Generator:
    """The expert's own generator for a scene: reproducible, independent of the scene sampler's."""
    return np.random.default_rng(
        np.random.SeedSequence([int(scene_seed), zlib.crc32(f"expert/{task}".encode())])
    )


@dataclass
class ExpertEpisode:
    """One expert rollout. ``frames`` (when recorded) maps ``upp.keys`` feature keys to (T, ...)
    arrays: table/wrist images uint8, state/action (T, 7), env_state (T, MAX_OBJECTS * 4)."""

    scene_seed: int
    task: str
    prompt: Prompt
    success: bool
    failure: str
    length: int
    errors: dict[str, float]
    others_moved_m: float
    """Largest displacement of a block the task does not involve (needless contact)."""
    path_length_m: float
    max_speed_m_s: float
    stats: ExpertStats
    frames: dict[str, np.ndarray] | None = field(default=None, repr=False)
    lead_in_steps: int = 0
    """Control steps another controller drove before the expert took over (``lead_in``); ``length``
    and ``frames`` cover the expert's part only."""


LeadIn = Callable[
    [Any, dict[str, np.ndarray], dict[str, Any]], tuple[dict[str, np.ndarray], dict[str, Any], bool]
]
"""(env, observation, info) just after reset -> (observation, info, ended) when the expert takes over."""


def run_expert_episode(
    env,
    seed: int,
    *,
    scene: SceneSpec | None = None,
    config: ExpertConfig | None = None,
    record: bool = True,
    lead_in: LeadIn | None = None,
) -> ExpertEpisode:
    """Reset ``env`` with scene ``seed`` (or ``scene``), run the expert for the resolved task until
    the episode terminates or is truncated. With ``record`` the camera images are rendered and
    every (observation, action) pair kept; without, only the physics runs (``step_state``).

    ``lead_in`` (e.g. :class:`upp.collect.takeover.PolicyLeadIn`) drives first; the expert then
    re-plans from the state it was left in, and only the expert's part is recorded and measured.
    An episode that ends during the lead-in is a failure ("ended during the lead-in").
    """
    if lead_in is not None and not record:
        raise ValueError("a lead_in controller needs record=True (it reads the env's observations)")
    obs, info = env.reset(seed=int(seed), options={"scene": scene} if scene is not None else None)
    task = info["task"]
    lead_steps = 0
    if lead_in is not None:
        obs, info, ended = lead_in(env, obs, info)
        lead_steps = int(info.get("tick", 0))
        if ended:
            return _lead_in_ended(seed, task.task, info, lead_steps)
    expert = make_expert(task.task, env.config, config, expert_rng(seed, task.task))
    ee = env.ee_pose()
    expert.reset(planar_state(env, ee, info["object_poses"]), task)
    involved = {task.source_index} | ({task.target_index} if task.target_index is not None else set())
    start_poses = info["object_poses"].copy()
    others = [i for i in range(len(start_poses)) if i not in involved]
    buf: dict[str, list[np.ndarray]] = {
        k: [] for k in (keys.IMAGE_TABLE, keys.IMAGE_WRIST, keys.STATE, keys.ACTION, keys.ENV_STATE)
    }
    others_moved, path_len, max_speed = 0.0, 0.0, 0.0
    prev_xy = ee[:2].copy()
    while True:
        state = planar_state(env, ee, info["object_poses"])
        action = expert.act(state)
        if record:
            buf[keys.IMAGE_TABLE].append(obs[keys.IMAGE_TABLE])
            buf[keys.IMAGE_WRIST].append(obs[keys.IMAGE_WRIST])
            buf[keys.STATE].append(obs[keys.STATE])
            buf[keys.ACTION].append(action.astype(np.float32))
            buf[keys.ENV_STATE].append(env_state_vector(info["object_poses"]))
            obs, _, terminated, truncated, info = env.step(action)
            ee = obs[keys.STATE].astype(np.float64)
        else:
            ee, _, terminated, truncated, info = env.step_state(action)
            ee = ee.astype(np.float64)
        step = float(np.linalg.norm(ee[:2] - prev_xy))
        path_len += step
        max_speed = max(max_speed, step * env.config.control_hz)
        prev_xy = ee[:2].copy()
        if others:
            moved = np.linalg.norm(info["object_poses"][others, :2] - start_poses[others, :2], axis=1)
            others_moved = max(others_moved, float(moved.max()))
        if terminated or truncated:
            break
    frames = {k: np.stack(v) for k, v in buf.items()} if record else None
    return ExpertEpisode(
        scene_seed=int(seed),
        task=task.task,
        prompt=info["prompt"],
        success=bool(info["success"]),
        failure=info["failure"],
        length=int(info["tick"]) - lead_steps,
        errors={k: float(v) if math.isfinite(v) else float("inf") for k, v in info["errors"].items()},
        others_moved_m=others_moved,
        path_length_m=path_len,
        max_speed_m_s=max_speed,
        stats=expert.stats,
        frames=frames,
        lead_in_steps=lead_steps,
    )


def _lead_in_ended(seed: int, task: str, info: dict[str, Any], lead_steps: int) -> ExpertEpisode:
    """The record of an episode that terminated or ran out of time before the expert took over."""
    return ExpertEpisode(
        scene_seed=int(seed),
        task=task,
        prompt=info["prompt"],
        success=False,
        failure=f"ended during the lead-in ({info.get('failure') or 'success or time limit'})",
        length=0,
        errors={k: float(v) if math.isfinite(v) else float("inf") for k, v in info["errors"].items()},
        others_moved_m=0.0,
        path_length_m=0.0,
        max_speed_m_s=0.0,
        stats=ExpertStats(),
        lead_in_steps=lead_steps,
    )
