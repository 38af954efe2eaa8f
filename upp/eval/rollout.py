"""Run a list of evaluation episodes over several environment processes.

A gymnasium vector env (``AsyncVectorEnv`` for more than one slot, autoreset disabled) holds
``n_envs`` :class:`~upp.eval.episodes.EvalEnv` slots; each slot takes the next pending episode as
soon as its current one ends, and a :class:`~upp.runtime.controller.RecedingHorizonController`
(with its motion guard) predicts chunks for the slots that need one. Slots with nothing left to run
hold their pose until the others finish.

Each episode draws its sampler noise from its own seed (:func:`episode_noise_seed`), so its result
does not depend on ``n_envs`` or on which episodes ran beside it, and an interrupted evaluation can
resume the missing episodes to the same results.
"""

from __future__ import annotations

import logging
import zlib
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from tqdm.auto import tqdm

from upp import keys
from upp.eval.episodes import EpisodeSpec
from upp.runtime.controller import RecedingHorizonController, env_tensor

log = logging.getLogger(__name__)

RecordFn = Callable[[int, dict[str, Any]], None]
"""Called with (index into the episode list, record) as each episode ends."""


def make_vector_env(make_env: Callable[[], gym.Env], n_envs: int) -> gym.vector.VectorEnv:
    """``n_envs`` slots in worker processes (one slot: in this process), autoreset disabled."""
    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs <= 0:
        raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
    fns = [make_env] * n_envs
    if n_envs == 1:
        return SyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED)
    return AsyncVectorEnv(fns, autoreset_mode=AutoresetMode.DISABLED, shared_memory=False, context="spawn")


def episode_noise_seed(noise_seed: int, spec: EpisodeSpec) -> int:
    """The sampler-noise seed of one episode: a function of ``noise_seed`` and the episode alone."""
    words = [
        int(noise_seed),
        zlib.crc32(spec.setting.encode()),
        int(spec.seed),
        zlib.crc32(spec.prompt_kind.encode()),
    ]
    return int(np.random.SeedSequence(words).generate_state(1, dtype=np.uint64)[0] >> 1)


def run_episodes(
    envs: gym.vector.VectorEnv,
    controller: RecedingHorizonController,
    episodes: Sequence[EpisodeSpec],
    goal_keys: Sequence[str] = (keys.GOAL,),
    progress: bool = True,
    noise_seed: int | None = None,
    on_record: RecordFn | None = None,
) -> list[dict[str, Any]]:
    """Run every episode once; returns their records in the order of ``episodes``.

    ``goal_keys``: which goal entries of the observation the policy reads (``Policy.goal_keys``).
    ``noise_seed``: seeds each episode's sampler noise (:func:`episode_noise_seed`); None draws it
    from torch's global RNG (then results depend on the batching). ``on_record`` sees each record
    as its episode ends (evaluations append it to disk there). Each record carries the episode's
    motion-guard counts under ``guard``.
    """
    n = envs.num_envs
    if controller.n_slots != n:
        raise ValueError(f"controller has {controller.n_slots} slots but the vector env has {n}")
    pending = list(enumerate(episodes))
    running: list[int | None] = [None] * n  # index into episodes per slot
    records: list[dict[str, Any] | None] = [None] * len(episodes)
    bar = tqdm(total=len(episodes), desc="rollouts", unit="ep", disable=not progress)

    def finish(slot: int, record: dict[str, Any]) -> None:
        index = running[slot]
        assert index is not None
        record = {**record, "guard": controller.guard_report(slot)}
        records[index] = record
        if on_record is not None:
            on_record(index, record)
        bar.update(1)

    def start(slots: list[int]) -> dict[str, np.ndarray]:
        """Reset ``slots``: each takes the next pending episode, or idles when none is left. An
        episode that fails at reset (its record says why) ends there and the slot takes the next."""
        while True:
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
            last = envs.get_attr("last_record")
            failed = [s for s in slots if running[s] is not None and last[s] is not None]
            for s in slots:
                if running[s] is not None and s not in failed:
                    spec = episodes[running[s]]
                    seed = None if noise_seed is None else episode_noise_seed(noise_seed, spec)
                    goal = {k: env_tensor(k, obs[k][s]) for k in goal_keys}
                    controller.reset(s, goal, noise_seed=seed)
            for s in failed:
                finish(s, last[s])
            if not failed:
                return obs
            slots = failed

    if not pending:
        return []
    if len(pending) < n:
        raise ValueError(f"{len(pending)} episodes for {n} env slots: use at most one slot per episode")
    obs = start(list(range(n)))
    while any(r is not None for r in running):
        active = np.array([r is not None for r in running])
        tensors = {k: env_tensor(k, obs[k]) for k in (*controller.observation_keys, keys.STATE)}
        actions = controller.act(tensors, active).numpy()
        hold = ~active
        actions[hold] = obs[keys.STATE][hold]  # idle slots keep their pose
        obs, _, terminated, truncated, _ = envs.step(actions)
        done = [s for s in range(n) if active[s] and (terminated[s] or truncated[s])]
        if done:
            last = envs.get_attr("last_record")
            for s in done:
                finish(s, last[s])
            obs = start(done)
    bar.close()
    missing = [i for i, r in enumerate(records) if r is None]
    if missing:
        raise RuntimeError(f"episodes {missing} produced no record")
    return records  # type: ignore[return-value]
