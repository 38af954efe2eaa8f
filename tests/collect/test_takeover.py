"""Policy takeover: the expert re-plans from where a lead-in controller left the scene, only its
part is recorded, and ``upp-collect takeover.checkpoint=...`` writes such episodes with a policy."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.hydra_utils import compose_config
from upp import keys
from upp.collect.collect import STATE_FILE, collect
from upp.collect.takeover import PolicyLeadIn, TakeoverConfig
from upp.data.reader import LeRobotReader
from upp.sim.config import EnvConfig
from upp.sim.env import PushEnv
from upp.sim.experts.rollout import run_expert_episode

SMALL = dict(image_width_px=64, image_height_px=48)


@pytest.fixture(scope="module")
def env():
    env = PushEnv(EnvConfig(scene="train/displacement", scene_split="train", **SMALL))
    yield env
    env.close()


class SideStep:
    """A lead-in that moves the EE 1 cm per step along +y, remembering where it left the env."""

    def __init__(self, steps: int) -> None:
        self.steps, self.handed_over = steps, None

    def __call__(self, env, obs, info):
        for _ in range(self.steps):
            action = obs[keys.STATE].astype(np.float64).copy()
            action[1] += 0.01
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                return obs, info, True
        self.handed_over = obs[keys.STATE].copy()
        return obs, info, False


def test_expert_takes_over_where_the_lead_in_left_and_only_its_part_is_recorded(env):
    plain = run_expert_episode(env, 3)
    lead = SideStep(8)
    taken = run_expert_episode(env, 3, lead_in=lead)
    assert plain.lead_in_steps == 0 and taken.lead_in_steps == 8
    assert taken.frames[keys.STATE].shape[0] == taken.length == taken.frames[keys.ACTION].shape[0]
    np.testing.assert_array_equal(taken.frames[keys.STATE][0], lead.handed_over)
    assert not np.allclose(taken.frames[keys.STATE][0], plain.frames[keys.STATE][0], atol=0.02)
    assert plain.success and taken.success  # the expert re-plans from the moved EE


def test_a_lead_in_that_ends_the_episode_is_a_failure(env):
    ended = run_expert_episode(env, 3, lead_in=lambda e, o, i: (o, i, True))
    assert not ended.success and ended.failure.startswith("ended during the lead-in")
    assert ended.length == 0 and ended.frames is None
    with pytest.raises(ValueError, match="record=True"):
        run_expert_episode(env, 3, lead_in=SideStep(1), record=False)


def test_lead_in_length_is_seeded_per_scene_and_in_range():
    cfg = TakeoverConfig("policy.ckpt", min_steps=5, max_steps=9)
    draws = [cfg.lead_in_steps(seed, "grouping") for seed in range(200)]
    assert set(draws) == set(range(5, 10))
    assert draws == [cfg.lead_in_steps(seed, "grouping") for seed in range(200)]
    assert not TakeoverConfig().enabled and cfg.enabled
    with pytest.raises(ValueError, match="min_steps <= max_steps"):
        TakeoverConfig("p.ckpt", min_steps=4, max_steps=3)
    with pytest.raises(ValueError, match=r"needs takeover\.checkpoint"):
        PolicyLeadIn(TakeoverConfig(), (48, 64))


def test_collect_with_a_policy_driving_first(tiny_checkpoint: Path, tmp_path: Path):
    root = tmp_path / "takeover"
    overrides = [
        f"output_dir={root}",
        "collect=tiny",
        "collect.episodes.grouping=0",
        "collect.episodes.singulation=0",
        "video.codec=h264",
        "progress=false",
        "workers=0",
        "env.image_width_px=64",
        "env.image_height_px=48",
        "takeover.min_steps=3",
        "takeover.max_steps=6",
    ]
    cfg = compose_config(
        "collect", [*overrides, f"takeover.checkpoint={tiny_checkpoint}"], output_dir=tmp_path
    )
    summary = collect(cfg)
    assert summary["kept"]["displacement"] == 2
    reader = LeRobotReader(root)
    reader.validate()
    lead = [int(v) for v in reader.episodes["upp/lead_in_steps"]]
    assert all(3 <= k <= 6 for k in lead)
    settings = json.loads((root / STATE_FILE).read_text())["settings"]
    assert settings["takeover"]["checkpoint"] == str(tiny_checkpoint)
    with pytest.raises(ValueError, match="takeover"):  # no silent mixing with expert-only episodes
        collect(compose_config("collect", overrides, output_dir=tmp_path))
    with pytest.raises(ValueError, match="collection env renders"):
        PolicyLeadIn(TakeoverConfig(str(tiny_checkpoint)), (72, 96))
