"""The rollout runner over a real vector env of EvalEnv slots."""

from __future__ import annotations

import dataclasses
import functools

import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from upp import keys
from upp.eval.episodes import EpisodeSpec
from upp.eval.rollout import run_episodes
from upp.eval.run import make_eval_env
from upp.runtime.controller import RecedingHorizonController
from upp.runtime.guard import GuardConfig
from upp.sim.config import EnvConfig


def hold_pose(batch: dict[str, torch.Tensor], noise: torch.Tensor) -> torch.Tensor:
    """A chunk that keeps the end effector where it is (B, 4, 7)."""
    return batch[keys.STATE][:, -1:].expand(-1, 4, -1)


def holding(n: int) -> RecedingHorizonController:
    obs_keys = (keys.IMAGE_TABLE, keys.IMAGE_WRIST, keys.STATE)
    return RecedingHorizonController(hold_pose, n, 2, 4, 4, obs_keys, guard=GuardConfig())


def test_more_episodes_than_slots_and_idle_slots(tmp_path):
    config = dataclasses.replace(EnvConfig(), image_height_px=48, image_width_px=64, time_limit_s=0.5)
    make = functools.partial(make_eval_env, config, "prompt", str(tmp_path))
    envs = SyncVectorEnv([make, make], autoreset_mode=AutoresetMode.DISABLED)
    agent = holding(2)
    episodes = [
        EpisodeSpec("table1/displacement", 0, record_video=True),
        EpisodeSpec("table1/grouping", 1, prompt_kind="vlm"),
        EpisodeSpec("table1/singulation", 2),
    ]
    records = run_episodes(envs, agent, episodes, progress=False)
    envs.close()
    assert [r["setting"] for r in records] == [e.setting for e in episodes]
    assert [r["task"] for r in records] == ["displacement", "grouping", "singulation"]
    assert all(
        r["length"] == config.max_ticks_for(r["task"]) and not r["success"] and r["failure"] == "timeout"
        for r in records
    )
    assert records[1]["prompt_kind"] == "vlm"
    assert records[0]["video"] and records[0]["video"].endswith("table1_displacement_seed0.mp4")
    assert records[2]["video"] is None
    # the same episodes give the same records (scenes come from the evaluation seed stream)
    envs = SyncVectorEnv([make], autoreset_mode=AutoresetMode.DISABLED)
    again = run_episodes(envs, holding(1), episodes, progress=False)
    envs.close()
    assert [r["prompt"] for r in again] == [r["prompt"] for r in records]
    assert [r["errors"] for r in again] == [r["errors"] for r in records]


def test_suite_scenes_never_repeat_training_scenes():
    """Evaluation seeds come from another stream than collection's: for the same seed and the
    same scene setting, the train and eval splits give different scenes."""
    from upp.eval.run import suite_episodes
    from upp.sim.scenes import scene_sampler

    suite = {"name": "t", "episodes_per_setting": 20, "settings": {"grouping": "table1/grouping"}}
    eval_scenes = {
        tuple(
            (o.x_m, o.y_m, o.theta_rad) for o in scene_sampler(e.setting, split="eval").sample(e.seed).objects
        )
        for e in suite_episodes(suite, "human", 0)
    }
    train = scene_sampler("train/grouping", split="train")
    train_scenes = {tuple((o.x_m, o.y_m, o.theta_rad) for o in train.sample(s).objects) for s in range(200)}
    assert len(eval_scenes) == 20 and not eval_scenes & train_scenes
    # even the training preset itself, drawn from the eval split, never repeats a training scene
    same_preset = scene_sampler("train/grouping", split="eval")
    eval_of_train = {
        tuple((o.x_m, o.y_m, o.theta_rad) for o in same_preset.sample(s).objects) for s in range(200)
    }
    assert not eval_of_train & train_scenes
