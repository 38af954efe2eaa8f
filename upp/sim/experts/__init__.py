"""Scripted experts for the three pushing skills, acting on the simulator's true planar state.

They stand in for the paper's teleoperator: closed loop at 10 Hz, smooth bounded motion, varied
but sensible contacts and approach sides (seeded), no needless contact with other blocks, and
re-planning when the block slips or turns. See ``base`` for the shared push machine and
``displacement`` / ``grouping`` / ``singulation`` for what each skill asks of it.

:func:`make_expert` builds a skill's expert; ``reset`` it on an episode's state and task, then
``act`` once per 10 Hz tick. Its tuned numbers are :class:`ExpertConfig` (Hydra group ``expert``);
``upp.sim.experts.rollout`` runs whole episodes.
"""

from __future__ import annotations

import numpy as np

from upp.prompt import TASKS
from upp.sim.config import EnvConfig
from upp.sim.experts.base import PushingExpert
from upp.sim.experts.config import (
    ApproachConfig,
    ContactConfig,
    DisplacementConfig,
    EdgeGuardConfig,
    ExpertConfig,
    FetchConfig,
    GroupingConfig,
    PushIntent,
    RepositionConfig,
    RouteConfig,
    SingulationConfig,
)
from upp.sim.experts.displacement import DisplacementExpert
from upp.sim.experts.grouping import GroupingExpert
from upp.sim.experts.planner import Workspace
from upp.sim.experts.pusher import PusherFootprint
from upp.sim.experts.singulation import SingulationExpert
from upp.sim.experts.state import PlanarState

EXPERTS: dict[str, type[PushingExpert]] = {
    "displacement": DisplacementExpert,
    "grouping": GroupingExpert,
    "singulation": SingulationExpert,
}


def make_expert(
    task: str,
    env_config: EnvConfig,
    config: ExpertConfig | None = None,
    rng: np.random.Generator | None = None,
) -> PushingExpert:
    """The expert for ``task`` with the geometry (gripper, workspace, height, rate) of ``env_config``."""
    if task not in EXPERTS:
        raise ValueError(f"task must be one of {list(TASKS)}, got {task!r}")
    kwargs = {}
    if task == "singulation":
        kwargs["clearance_r_m"] = env_config.thresholds.singulation_r_m
    return EXPERTS[task](
        config or ExpertConfig(),
        PusherFootprint.from_gripper(env_config.gripper),
        Workspace(*env_config.workspace_x_m, *env_config.workspace_y_m),
        env_config.ee_height_m,
        1.0 / env_config.control_hz,
        rng if rng is not None else np.random.default_rng(),
        **kwargs,
    )


__all__ = [
    "EXPERTS",
    "ApproachConfig",
    "ContactConfig",
    "DisplacementConfig",
    "EdgeGuardConfig",
    "ExpertConfig",
    "FetchConfig",
    "GroupingConfig",
    "PlanarState",
    "PushIntent",
    "PushingExpert",
    "RepositionConfig",
    "RouteConfig",
    "SingulationConfig",
    "make_expert",
]
