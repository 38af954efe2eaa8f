"""The one receding-horizon controller: observation windows, action queues, guarded commands.

:class:`RecedingHorizonController` keeps, for each of ``n_slots`` command streams (env slots, a
robot), its own window of the last T_obs observations (the first observation repeated after a
reset, as the dataset pads episode starts) and its own queue of actions. A slot whose queue is
empty gets a fresh chunk of T_pred actions, of which the first T_exec are executed; slots finish and
restart at different ticks, so chunks are predicted for just the slots that need one, in one batch.
With a :class:`~upp.runtime.guard.MotionGuard` per slot, every action leaves through the guard.

Sampling noise: a slot reset with a ``noise_seed`` draws its chunks' initial noise from its own
generator, so an episode's actions do not depend on which other episodes share the batch (or on
how many env processes ran the evaluation); without one, noise comes from torch's global RNG.

Coherent chunks (``candidates`` > 1, after Liu et al., "Bidirectional Decoding", 2024, backward
coherence only): each new chunk is drawn ``candidates`` times (one batch, each with its own noise),
and the slot keeps the candidate whose first T_pred - T_exec positions lie nearest the not yet
executed tail of its previous chunk. A policy that may push a block from several faces then keeps
to the one it chose instead of switching at every chunk; the first chunk of an episode is the first
candidate, so ``candidates=1`` and the first chunk are what they always were.

Everything the controller touches is torch and numpy: a robot-side process can run it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import torch
from torch import Tensor

from upp import keys, validate
from upp.runtime.guard import GuardConfig, MotionGuard

ChunkFn = Callable[[Mapping[str, Tensor], Tensor], Tensor]
"""(batch, noise (B, T_pred, 7)) -> actions (B, T_pred, 7); batch holds the T_obs window of each
observation key (images uint8 (B, T_obs, 3, H, W)) and the goal entries (B, ...)."""


def env_tensor(key: str, value: np.ndarray | Tensor) -> Tensor:
    """One env observation entry as the policy reads it: camera images (..., H, W, 3) uint8 become
    (..., 3, H, W) uint8, everything else float32."""
    t = value if isinstance(value, Tensor) else torch.from_numpy(np.ascontiguousarray(value))
    if key in keys.CAMERAS or key == keys.GOAL_IMAGE:
        return t.movedim(-1, -3)
    return t.float()


class RecedingHorizonController:
    """Per-slot observation windows and action queues around a chunk predictor.

    Args:
        chunk_fn: the policy's chunk sampler (``Policy.predict_chunk`` or an exported module's).
        n_slots: number of independent command streams.
        n_obs_steps, n_action_steps, horizon: T_obs, T_exec and T_pred.
        observation_keys: the per-step entries the policy reads (the window's keys).
        device: where batches are sent.
        guard: the motion guard's limits; every slot gets its own guard. ``None``: no guard (only
            for model-level use such as ``Policy.select_action``; every path to an env or a robot
            passes one).
        candidates: chunks drawn per prediction, the most coherent one kept (module doc; 1: off).
        episode_keys: per-episode entries the policy reads (``Policy.episode_keys``): each slot
            keeps its first observation's value of the source key (``keys.EPISODE_START_SOURCES``)
            until its next reset and adds it to every batch it predicts from.
    """

    def __init__(
        self,
        chunk_fn: ChunkFn,
        n_slots: int,
        n_obs_steps: int,
        n_action_steps: int,
        horizon: int,
        observation_keys: Sequence[str],
        device: torch.device | str = "cpu",
        guard: GuardConfig | None = None,
        candidates: int = 1,
        episode_keys: Sequence[str] = (),
    ) -> None:
        self.candidates = validate.integer("candidates", candidates, 1)
        for k in episode_keys:
            source = keys.EPISODE_START_SOURCES.get(k)
            if source is None or source not in observation_keys:
                raise ValueError(
                    f"episode key {k!r} must be one of {sorted(keys.EPISODE_START_SOURCES)} with its "
                    f"per-step source among the observation keys {list(observation_keys)}"
                )
        self.episode_keys = tuple(episode_keys)
        if n_slots <= 0 or n_obs_steps <= 0 or n_action_steps <= 0:
            raise ValueError(
                f"n_slots, n_obs_steps, n_action_steps must be positive, got {n_slots}, {n_obs_steps}, {n_action_steps}"
            )
        if n_action_steps > horizon:
            raise ValueError(f"n_action_steps (T_exec) {n_action_steps} exceeds the chunk length {horizon}")
        self.chunk_fn = chunk_fn
        self.n_slots, self.n_obs_steps, self.n_action_steps = n_slots, n_obs_steps, n_action_steps
        self.horizon = horizon
        self.observation_keys = tuple(observation_keys)
        self.device = torch.device(device)
        self.guards = [MotionGuard(guard) for _ in range(n_slots)] if guard is not None else None
        self._history: list[deque[dict[str, Tensor]]] = [deque(maxlen=n_obs_steps) for _ in range(n_slots)]
        self._queue: list[deque[Tensor]] = [deque() for _ in range(n_slots)]
        self._goal: list[dict[str, Tensor]] = [{} for _ in range(n_slots)]
        self._noise: list[torch.Generator | None] = [None] * n_slots
        self._last: list[Tensor | None] = [None] * n_slots  # each slot's previous chunk (coherence)
        self._start: list[dict[str, Tensor]] = [{} for _ in range(n_slots)]  # the episode's first values

    def reset(self, slot: int, goal: Mapping[str, Tensor], noise_seed: int | None = None) -> None:
        """Start a new episode in ``slot`` with its goal entries (policy layout, no batch dim)."""
        self._history[slot].clear()
        self._queue[slot].clear()
        self._last[slot] = None
        self._start[slot] = {}
        self._goal[slot] = dict(goal)
        self._noise[slot] = None if noise_seed is None else torch.Generator().manual_seed(int(noise_seed))
        if self.guards is not None:
            self.guards[slot].reset()

    def set_goal(self, slot: int, goal: Mapping[str, Tensor]) -> None:
        """Replace the slot's goal entries for the chunks it predicts from now on (history and
        queued actions stay)."""
        self._goal[slot] = dict(goal)

    def guard_report(self, slot: int) -> dict[str, int]:
        """The slot's guard counts since its last reset (empty without a guard)."""
        return self.guards[slot].report() if self.guards is not None else {}

    def _draw_noise(self, slots: Sequence[int]) -> Tensor:
        shape = (self.horizon, keys.ACTION_DIM)
        if all(self._noise[s] is None for s in slots):
            return torch.randn((len(slots), *shape))  # one draw: the global stream, as predict_chunk
        return torch.stack(
            [
                torch.randn(shape, generator=self._noise[s])
                if self._noise[s] is not None
                else torch.randn(shape)
                for s in slots
            ]
        )

    def _predict(self, slots: Sequence[int]) -> Tensor:
        """(len(slots), T_pred, 7) chunks on the CPU: one draw, or the most coherent of ``candidates``."""
        n = self.candidates
        if n == 1:
            return (
                self.chunk_fn(self._batch(slots), self._draw_noise(slots).to(self.device))
                .detach()
                .float()
                .cpu()
            )
        # Row r * len(slots) + i is candidate r of slot i; each slot's noises come from its own stream.
        noise = torch.stack([self._draw_noise(slots) for _ in range(n)], dim=0).flatten(0, 1)
        batch = {k: v.repeat(n, *([1] * (v.dim() - 1))) for k, v in self._batch(slots).items()}
        chunks = self.chunk_fn(batch, noise.to(self.device)).detach().float().cpu()
        if chunks.ndim != 3 or chunks.shape[0] != n * len(slots):
            raise ValueError(
                f"chunk predictor returned shape {tuple(chunks.shape)}, expected ({n * len(slots)}, T_pred, 7)"
            )
        chunks = chunks.reshape(n, len(slots), *chunks.shape[1:])
        keep = chunks.shape[2] - self.n_action_steps
        chosen = chunks[0].clone()
        for i, s in enumerate(slots):
            last = self._last[s]
            if last is None or keep == 0:
                continue
            tail = last[self.n_action_steps :, : keys.POSITION_DIMS]  # what the last chunk planned next
            gap = (chunks[:, i, :keep, : keys.POSITION_DIMS] - tail).norm(dim=-1).mean(dim=-1)  # (n,)
            chosen[i] = chunks[int(gap.argmin()), i]
        return chosen

    def _batch(self, slots: Sequence[int]) -> dict[str, Tensor]:
        batch = {
            k: torch.stack([torch.stack([f[k] for f in self._history[s]]) for s in slots]).to(self.device)
            for k in self.observation_keys
        }  # images (B, T_obs, 3, H, W) uint8, state (B, T_obs, 7)
        for k in self._goal[slots[0]]:
            batch[k] = torch.stack([self._goal[s][k] for s in slots]).to(self.device)
        for k in self.episode_keys:  # (B, ...) each slot's value at its episode's first observation
            batch[k] = torch.stack([self._start[s][k] for s in slots]).to(self.device)
        return batch

    @torch.no_grad()
    def act(self, obs: Mapping[str, Tensor], active: np.ndarray | Sequence[bool] | None = None) -> Tensor:
        """Actions (n_slots, 7) float64 on the CPU for one tick of observations (each (n_slots, ...),
        policy layout: see :func:`env_tensor`).

        Only ``active`` slots (default: all) observe and act; inactive slots get NaN rows, which
        the caller must not send anywhere. With a guard, ``obs`` must hold ``STATE`` (the measured
        EE pose) and the rows are the guarded commands.
        """
        active = np.ones(self.n_slots, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        slots = [int(s) for s in np.flatnonzero(active)]
        missing = [k for k in self.observation_keys if k not in obs]
        if missing:
            raise KeyError(f"observation is missing {missing}; got {sorted(obs)}")
        for s in slots:
            frame = {k: obs[k][s] for k in self.observation_keys}
            history = self._history[s]
            if not history:  # the episode's first observation
                self._start[s] = {k: frame[keys.EPISODE_START_SOURCES[k]] for k in self.episode_keys}
            history.extend([frame] * (self.n_obs_steps if not history else 1))
        need = [s for s in slots if not self._queue[s]]
        if need:
            chunk = self._predict(need)  # (B, T_pred, 7)
            if chunk.ndim != 3 or chunk.shape[0] != len(need) or chunk.shape[1] < self.n_action_steps:
                raise ValueError(
                    f"chunk predictor returned shape {tuple(chunk.shape)}, expected ({len(need)}, >= {self.n_action_steps}, 7)"
                )
            for row, s in enumerate(need):
                self._queue[s].extend(chunk[row, : self.n_action_steps])
                self._last[s] = chunk[row]
        actions = torch.full((self.n_slots, keys.ACTION_DIM), float("nan"), dtype=torch.float64)
        for s in slots:
            action = self._queue[s].popleft()
            if self.guards is not None:
                current = obs[keys.STATE][s]
                action = torch.from_numpy(self.guards[s](action.numpy(), np.asarray(current)))
            actions[s] = action
        return actions
