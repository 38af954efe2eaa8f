"""Built grouping scenes for the expert's planning tests: 120 x 30 mm blocks, EE near the robot."""

from __future__ import annotations

import numpy as np

from upp.sim.config import EnvConfig
from upp.sim.experts import make_expert
from upp.sim.experts.grouping import GroupingExpert
from upp.sim.experts.state import PlanarState
from upp.sim.spec import TaskSpec

HALF = (0.06, 0.015)  # a 120 x 30 mm block
CFG = EnvConfig()  # workspace x 0.15-0.45 m, y -0.30-0.30 m


def grouping_expert(poses: list[list[float]], seed: int = 0) -> tuple[GroupingExpert, PlanarState]:
    """A grouping expert reset on ``poses`` (target first, then the source, then any others)."""
    state = PlanarState(np.array(poses), np.tile(HALF, (len(poses), 1)), np.array([0.17, 0.0]), 0.0)
    expert = make_expert("grouping", CFG, rng=np.random.default_rng(seed))
    assert isinstance(expert, GroupingExpert)
    expert.reset(state, TaskSpec("grouping", 1, target_index=0))
    return expert, state
