"""Run a list of evaluation episodes over several environment processes.

A gymnasium vector env (``AsyncVectorEnv`` for more than one slot, autoreset disabled) holds
``n_envs`` :class:`~upp.eval.episodes.EvalEnv` slots; each slot takes the next pending episode as
soon as its current one ends, and the :class:`~upp.eval.agent.PolicyAgent` predicts chunks for the
slots that need one. Slots with nothing left to run hold their pose until the others finish.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from tqdm.auto import tqdm

from upp import keys
from upp.eval.agent import PolicyAgent
from upp.eval.episodes import EpisodeSpec

log = logging.getLogger(__name__)


def make_vector_env(make_env: Callable[[], gym.Env], n_envs: int) -> gym.vector.VectorEnv:
    """``n_envs`` slots in worker processes (one slot: in this process), autoreset disabled."""
    if n_envs <= 0:
        raise ValueError(f"n_envs must be positive, got {n_envs}")
    fns = [make_env] * n_envs
    if n_envs == 1:
        return SyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED)
    return AsyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED, shared_memory=False, context="spawn")


def run_episodes(
    envs: gym.vector.VectorEnv,
    agent: PolicyAgent,
    episodes: Sequence[EpisodeSpec],
    goal_keys: Sequence[str] = (keys.GOAL,),
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run every episode once; returns their records in the order of ``episodes``.

    ``goal_keys``: which goal entries of the observation the policy reads (``Policy.goal_keys``).
    """
    n = envs.num_envs
    if agent.n_envs != n:
        raise ValueError(f"agent has {agent.n_envs} slots but the vector env has {n}")
    pending = list(enumerate(episodes))
    running: list[int | None] = [None] * n  # index into episodes per slot
    records: list[dict[str, Any] | None] = [None] * len(episodes)
    bar = tqdm(total=len(episodes), desc="rollouts", unit="ep", disable=not progress)

    def start(slots: list[int]) -> dict[str, np.ndarray]:
        """Reset ``slots``: each takes the next pending episode, or idles when none is left."""
        current = list(envs.get_attr("next_episode"))
        for s in slots:
            if pending:
                running[s], current[s] = pending.pop(0)
            else:
                running[s], current[s] = None, None
        envs.set_attr("next_episode", current)
        mask = np.zeros(n, dtype=bool)
        mask[slots] = True
        obs, _ = envs.reset(options={"reset_mask": mask})
        for s in slots:
            if running[s] is not None:
                agent.reset(s, {k: obs[k][s] for k in goal_keys})
        return obs

    if not pending:
        return []
    if len(pending) < n:
        raise ValueError(f"{len(pending)} episodes for {n} env slots: use at most one slot per episode")
    obs = start(list(range(n)))
    while any(r is not None for r in running):
        active = np.array([r is not None for r in running])
        actions = agent.act(obs, active)
        hold = ~active
        actions[hold] = obs[keys.STATE][hold]  # idle slots keep their pose
        obs, _, terminated, truncated, _ = envs.step(actions)
        done = [s for s in range(n) if active[s] and (terminated[s] or truncated[s])]
        if done:
            last = envs.get_attr("last_record")
            for s in done:
                records[running[s]] = last[s]
                bar.update(1)
            obs = start(done)
    bar.close()
    missing = [i for i, r in enumerate(records) if r is None]
    if missing:
        raise RuntimeError(f"episodes {missing} produced no record")
    return records  # type: ignore[return-value]
