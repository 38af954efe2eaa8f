"""Cleaning episodes: dropped steps, bounded retries, open vs closed loop, the scene sampler."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torchvision  # noqa: F401  (before any EGL context: importing it after one crashed the process)

from tests.clean.conftest import make_scene
from upp.clean.env import CleanEnv
from upp.clean.episode import CleaningEpisode, EpisodeConfig
from upp.clean.planners import OraclePlanner
from upp.clean.primitives import ExpertPusher, Pusher
from upp.clean.scene import CleaningSampler
from upp.runtime.loading import load_policy_file
from upp.sim.geometry import polygon_separation
from upp.sim.scenes import footprint


def test_the_cleaning_sampler_is_deterministic_and_keeps_objects_apart() -> None:
    sampler = CleaningSampler()
    a, b = sampler.sample(3), sampler.sample(3)
    assert a == b and a.n_objects == 4 and a != sampler.sample(4)
    for seed in range(5):
        objs = sampler.sample(seed).objects
        feet = [footprint(o) for o in objs]
        assert all(polygon_separation(feet[i], feet[j]) >= 0.02 - 1e-9 for i in range(4) for j in range(i))
        assert all(0.15 <= o.x_m <= 0.45 and -0.30 <= o.y_m <= 0.30 for o in objs)


def test_open_loop_drops_the_step_whose_target_went_with_a_multi_object_grasp(env: CleanEnv) -> None:
    # A ready pair (side by side, aligned) and two singles: Grasp(0) takes 0 and 1, Grasp(1) is dropped.
    scene = make_scene([(0.30, -0.10, 0.0), (0.30, -0.065, 0.0), (0.36, 0.15, 1.2), (0.22, 0.12, 2.0)])
    runner = CleaningEpisode(env, OraclePlanner(), _NoPush(), EpisodeConfig(loop="open"))
    rec = runner.run(0, scene=scene)
    ops = [(s["op"], s["labels"], bool(s.get("dropped"))) for s in rec["steps"]]
    assert ops[:2] == [("grasp", [0], False), ("grasp", [1], True)]
    assert rec["steps"][0]["delivered"] == [0, 1]
    assert rec["success"] and rec["delivered"] == 4 and rec["grasp_attempts"] == 3 and rec["pushes"] == 0
    assert len(rec["plans"]) == 1  # open loop: one plan


class _NoPush:
    """Stands in for the pusher where a test's plans hold no Group (never called)."""

    def begin_episode(self, seed: int) -> None:
        pass

    def reset(self, *_):  # pragma: no cover - a Group here would be a test bug
        raise AssertionError("no Group expected")


@pytest.fixture(scope="module")
def pusher() -> Pusher:
    return Pusher(load_policy_file("cpu_x3"))


def test_a_failed_group_is_retried_once_then_the_pair_is_grasped_singly(
    env: CleanEnv, pusher: Pusher
) -> None:
    # A near, similarly aligned pair: the oracle plans Group(0, 1); with a 2-tick bound it fails.
    scene = make_scene([(0.32, -0.08, 0.0), (0.32, 0.02, 0.15)])
    runner = CleaningEpisode(
        env, OraclePlanner(), pusher, EpisodeConfig(loop="closed", max_retries=1, group_max_ticks=2)
    )
    rec = runner.run(0, scene=scene)
    groups = [s for s in rec["steps"] if s["op"] == "group"]
    assert [g["try"] for g in groups] == [1, 2] and not any(g["success"] for g in groups)
    assert all(g["ticks"] == 2 and g["failure"] == "timeout" for g in groups)
    grasps = [s for s in rec["steps"] if s["op"] == "grasp"]
    assert sorted(lab for g in grasps for lab in g["delivered"]) == [0, 1]
    assert rec["success"] and rec["pushes"] == 2 and len(rec["plans"]) == 1 + len(rec["steps"]) - 1
    assert rec["plans"][-1]["plan"] == [{"op": "grasp", "target": 0}]  # the last object alone


def test_a_retried_group_pushes_the_other_object_when_roles_swap(env: CleanEnv, pusher: Pusher) -> None:
    # The same failing pair: with retry_swaps_roles the second try pushes object 1 toward object 0,
    # the third object 0 again; the tries count per pair, so the pair is still given up after them.
    scene = make_scene([(0.32, -0.08, 0.0), (0.32, 0.02, 0.15)])
    cfg = EpisodeConfig(loop="closed", max_retries=2, retry_swaps_roles=True, group_max_ticks=2)
    rec = CleaningEpisode(env, OraclePlanner(), pusher, cfg).run(0, scene=scene)
    groups = [s for s in rec["steps"] if s["op"] == "group"]
    assert [g["labels"] for g in groups] == [[0, 1], [1, 0], [0, 1]]
    assert [g["try"] for g in groups] == [1, 2, 3] and rec["success"] and rec["pushes"] == 3


def test_an_episode_meets_the_same_noise_whatever_ran_before_it(env: CleanEnv, pusher: Pusher) -> None:
    # The policy's sampling noise is seeded per (noise seed, scene seed, Group): scene 7 alone and
    # scene 7 after scene 3 give the same pushes (a resumed run reproduces an uninterrupted one).
    runner = CleaningEpisode(
        env, OraclePlanner(), pusher, EpisodeConfig(max_primitives=2, group_max_ticks=15)
    )

    def pushes(rec: dict) -> list:
        return [(s["labels"], s["ticks"], s["errors"]) for s in rec["steps"] if s["op"] == "group"]

    first = pushes(runner.run(7))
    runner.run(3)
    assert first and pushes(runner.run(7)) == first


def test_the_grasp_only_baseline_never_pushes(env: CleanEnv) -> None:
    scene = make_scene([(0.32, -0.08, 0.0), (0.32, 0.02, 0.15)])
    rec = CleaningEpisode(env, OraclePlanner(), None, EpisodeConfig(grasp_only=True)).run(0, scene=scene)
    assert all(s["op"] == "grasp" for s in rec["steps"]) and rec["pushes"] == 0 and rec["success"]


def test_bad_episode_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="loop must be one of"):
        EpisodeConfig(loop="sometimes")
    with pytest.raises(ValueError, match="max_retries"):
        EpisodeConfig(max_retries=-1)
    with pytest.raises(ValueError, match="needs a pushing policy"):
        CleaningEpisode(CleanEnv.__new__(CleanEnv), OraclePlanner(), None, EpisodeConfig())
    assert math.isfinite(EpisodeConfig().grid.res_m) and np.prod(EpisodeConfig().grid.shape) > 0


def test_with_the_scripted_expert_as_group_the_next_grasp_spans_the_grouped_pair(env: CleanEnv) -> None:
    scene = make_scene([(0.33, -0.10, 0.1), (0.32, 0.0, 0.3)])
    runner = CleaningEpisode(env, OraclePlanner(), ExpertPusher(0), EpisodeConfig(group_max_ticks=200))
    rec = runner.run(0, scene=scene)
    group, grasp = rec["steps"][0], rec["steps"][1]
    assert group["op"] == "group" and group["success"] and group["errors"]["pair_distance_m"] < 0.05
    assert grasp["op"] == "grasp" and grasp["candidate"]["labels"] == [0, 1] and grasp["delivered"]
    # Physics decides how many it holds (here one of the two slips out), the loop clears the rest.
    assert rec["success"] and rec["grasp_attempts"] <= 2
