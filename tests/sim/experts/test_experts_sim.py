"""The experts in the real ``PushEnv``: success on seeded training scenes, smooth planar motion
within the env's limits, determinism, seeded variety, and no needless contact.

Physics only (``step_state``, no rendering) keeps this fast; the 200-scene figures are measured by
``scripts/bench_experts.py``. Seeds 100-109 were not used while tuning the experts (0-59 were).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp.keys import env_state_vector
from upp.sim.config import EnvConfig
from upp.sim.env import PushEnv
from upp.sim.experts import ExpertConfig, make_expert
from upp.sim.experts.rollout import expert_rng, planar_state, run_expert_episode

SEEDS = range(100, 110)
# Required successes out of 10 (the 90% bar; grouping 10/10 measured here). Grouping is
# still below 95% over seeds 0-199 (see scripts/bench_experts.py).
MIN_SUCCESS = {"displacement": 9, "grouping": 9, "singulation": 9}


@pytest.fixture(scope="module")
def envs():
    made = {t: PushEnv(EnvConfig(scene=f"train/{t}")) for t in MIN_SUCCESS}
    yield made
    for env in made.values():
        env.close()


@pytest.mark.parametrize("task", list(MIN_SUCCESS))
def test_expert_succeeds_on_seeded_training_scenes(envs, task):
    episodes = [run_expert_episode(envs[task], seed, record=False) for seed in SEEDS]
    assert all(ep.task == task for ep in episodes)
    wins = sum(ep.success for ep in episodes)
    assert wins >= MIN_SUCCESS[task], (
        f"{task}: {wins}/10 successes, failed seeds {[e.scene_seed for e in episodes if not e.success]}"
    )
    limit = envs[task].config.max_ticks_for(task)
    assert all(ep.length <= limit for ep in episodes)  # bounded length
    if task == "displacement":  # nothing else to touch: the other blocks stay put
        assert sum(ep.others_moved_m > 0.01 for ep in episodes if ep.success) <= 1


def _actions(
    env: PushEnv, seed: int, rng_seed: int | None = None, max_ticks: int = 120
) -> tuple[np.ndarray, list]:
    _, info = env.reset(seed=seed)
    task = info["task"]
    rng = expert_rng(seed, task.task) if rng_seed is None else np.random.default_rng(rng_seed)
    expert = make_expert(task.task, env.config, ExpertConfig(), rng)
    ee = env.ee_pose()
    expert.reset(planar_state(env, ee, info["object_poses"]), task)
    actions, changed = [], []
    for _ in range(max_ticks):
        a = expert.act(planar_state(env, ee, info["object_poses"]))
        actions.append(a)
        ee, _, terminated, truncated, info = env.step_state(a)
        changed.append(info["action_changed"])
        if terminated or truncated:
            break
    return np.array(actions), changed  # (T, 7)


def test_motion_is_smooth_planar_and_within_env_limits(envs):
    env = envs["grouping"]
    cfg = ExpertConfig()
    dt = 1.0 / env.config.control_hz
    for seed in (100, 101):
        actions, changed = _actions(env, seed)
        xy = actions[:, :2]
        vel = np.diff(xy, axis=0) / dt  # (T-1, 2)
        acc = np.diff(vel, axis=0) / dt
        assert np.linalg.norm(vel, axis=1).max() <= cfg.max_speed_m_s + 1e-6
        assert np.linalg.norm(acc, axis=1).max() <= cfg.max_accel_m_s2 + 1e-6
        assert np.allclose(actions[:, 2], env.config.ee_height_m)  # fixed height
        assert np.allclose(actions[:, 4:6], 0.0) and np.allclose(np.linalg.norm(actions[:, 3:], axis=1), 1.0)
        yaw = 2 * np.arctan2(actions[:, 6], actions[:, 3])
        assert np.abs(np.diff(np.unwrap(yaw))).max() <= cfg.max_yaw_rate_rad_s * dt + 1e-6
        # The env never had to project, clip or slow the expert's commands.
        assert not any(any(c.values()) for c in changed)


def test_same_seed_same_actions_and_seeded_variety(envs):
    env = envs["displacement"]
    a1, _ = _actions(env, 103, max_ticks=60)
    a2, _ = _actions(env, 103, max_ticks=60)
    assert np.array_equal(a1, a2)
    # The same scene with other expert seeds: the first contact point varies (multimodal demos).
    _, info = env.reset(seed=103)
    state = planar_state(env, env.ee_pose(), info["object_poses"])
    contacts = []
    for k in range(8):
        expert = make_expert("displacement", env.config, rng=np.random.default_rng(k))
        expert.reset(state, info["task"])
        expert.act(state)
        contacts.append((expert.plan.contact.face, expert.plan.contact.offset_m))
    assert len({(f, round(o, 3)) for f, o in contacts}) >= 4
    assert float(np.std([o for _, o in contacts])) > 0.003


def test_env_state_vector_layout():
    poses = np.array([[0.3, -0.1, 0.5], [0.2, 0.1, -1.0]])
    v = env_state_vector(poses)
    assert v.shape == (24,) and v.dtype == np.float32
    assert np.allclose(v[:8], [0.3, -0.1, 0.5, 1.0, 0.2, 0.1, -1.0, 1.0]) and not v[8:].any()
    with pytest.raises(ValueError, match="at most"):
        env_state_vector(np.zeros((7, 3)))


def test_expert_rejects_a_mismatched_task(envs):
    env = envs["displacement"]
    _, info = env.reset(seed=100)
    expert = make_expert("grouping", env.config, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="grouping"):
        expert.reset(planar_state(env, env.ee_pose(), info["object_poses"]), info["task"])
    with pytest.raises(ValueError, match="task must be one of"):
        make_expert("stacking", env.config)
    assert math.isfinite(float(info["errors"]["distance_m"]))
