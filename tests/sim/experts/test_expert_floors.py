"""Regression floors of the scripted experts, on the scenes their rules were tuned on and on scenes
of the same distribution that no rule was tuned on (``slow``: 3.5 min on one core).

A rule that wins a training scene and loses held-out ones is overfitting; this test sees both.
The floors sit below the measured rates (docs/results.md, Experts) by about the 40-scene sampling
spread, so that a real regression fails and noise does not.
"""

from __future__ import annotations

import pytest

from upp.sim.config import EnvConfig
from upp.sim.env import PushEnv
from upp.sim.experts.rollout import run_expert_episode

HELD_OUT_SEED_OFFSET = 10_000  # as scripts/bench_experts.py: seeds no rule was tuned on
SCENES = 40
FLOORS = {  # (training seeds 0-39, held-out seeds 10,000-10,039)
    "displacement": (0.90, 0.85),
    "grouping": (0.875, 0.875),
    "singulation": (0.90, 0.85),
}


def _rate(task: str, first_seed: int) -> float:
    env = PushEnv(EnvConfig(scene=f"train/{task}"))
    try:
        wins = [
            run_expert_episode(env, s, record=False).success for s in range(first_seed, first_seed + SCENES)
        ]
    finally:
        env.close()
    return sum(wins) / len(wins)


@pytest.mark.slow
@pytest.mark.parametrize("task", list(FLOORS))
def test_experts_hold_their_floor_on_training_and_held_out_scenes(task: str):
    train_floor, held_out_floor = FLOORS[task]
    train, held_out = _rate(task, 0), _rate(task, HELD_OUT_SEED_OFFSET)
    assert train >= train_floor, f"{task}: {train:.0%} on training scenes (floor {train_floor:.0%})"
    assert held_out >= held_out_floor, (
        f"{task}: {held_out:.0%} on held-out scenes (floor {held_out_floor:.0%})"
    )
