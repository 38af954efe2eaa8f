"""Run a chunking policy in several environments at once.

``PolicyAgent`` keeps, for every environment slot, its own window of the last ``n_obs_steps``
observations (the first observation repeated at reset, as the dataset pads episode starts) and its
own queue of actions; a slot whose queue is empty gets a fresh chunk of ``horizon`` actions, of
which the first ``n_action_steps`` are executed (receding horizon). Slots finish and restart at
different ticks, so chunks are predicted for just the slots that need one.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence

import numpy as np
import torch

from upp import keys

ChunkFn = Callable[[dict[str, torch.Tensor]], torch.Tensor]
"""batch (keys of ``upp.keys``; images uint8 (B, T_obs, 3, H, W)) -> actions (B, T_pred, 7)."""

DEFAULT_OBS_KEYS = (keys.IMAGE_TABLE, keys.IMAGE_WRIST, keys.STATE)


def _to_tensor(key: str, value: np.ndarray) -> torch.Tensor:
    t = torch.from_numpy(np.ascontiguousarray(value))
    if key in keys.CAMERAS or key == keys.GOAL_IMAGE:
        return t.permute(2, 0, 1)  # (H, W, 3) -> (3, H, W), still uint8
    return t.float()


class PolicyAgent:
    """Per-slot observation windows and action queues around a chunk predictor.

    Args:
        predict_chunk: the policy's chunk sampler (``Policy.predict_chunk``, or an exported module).
        n_envs: number of environment slots.
        n_obs_steps, n_action_steps: T_obs and T_exec.
        device: where batches are sent.
    """

    def __init__(
        self,
        predict_chunk: ChunkFn,
        n_envs: int,
        n_obs_steps: int,
        n_action_steps: int,
        device: torch.device | str = "cpu",
        observation_keys: Sequence[str] = DEFAULT_OBS_KEYS,
    ) -> None:
        if n_envs <= 0 or n_obs_steps <= 0 or n_action_steps <= 0:
            raise ValueError(
                f"n_envs, n_obs_steps, n_action_steps must be positive, got {n_envs}, {n_obs_steps}, {n_action_steps}"
            )
        self.predict_chunk = predict_chunk
        self.n_envs, self.n_obs_steps, self.n_action_steps = n_envs, n_obs_steps, n_action_steps
        self.device = torch.device(device)
        self.observation_keys = tuple(observation_keys)
        self._history: list[deque[dict[str, torch.Tensor]]] = [
            deque(maxlen=n_obs_steps) for _ in range(n_envs)
        ]
        self._queue: list[deque[np.ndarray]] = [deque() for _ in range(n_envs)]
        self._goal: list[dict[str, torch.Tensor]] = [{} for _ in range(n_envs)]

    def reset(self, slot: int, goal: dict[str, np.ndarray]) -> None:
        """Start a new episode in ``slot`` with its goal (``GOAL`` (8,) and/or ``GOAL_IMAGE`` (H, W, 3))."""
        self._history[slot].clear()
        self._queue[slot].clear()
        self._goal[slot] = {k: _to_tensor(k, v) for k, v in goal.items()}

    def _observe(self, slot: int, obs: dict[str, np.ndarray]) -> None:
        frame = {k: _to_tensor(k, obs[k]) for k in self.observation_keys}
        history = self._history[slot]
        if not history:
            history.extend([frame] * self.n_obs_steps)
        else:
            history.append(frame)

    def _batch(self, slots: Sequence[int]) -> dict[str, torch.Tensor]:
        batch = {
            k: torch.stack([torch.stack([f[k] for f in self._history[s]]) for s in slots]).to(self.device)
            for k in self.observation_keys
        }  # images (B, T_obs, 3, H, W) uint8, state (B, T_obs, 7)
        for k in self._goal[slots[0]]:
            batch[k] = torch.stack([self._goal[s][k] for s in slots]).to(self.device)
        return batch

    @torch.no_grad()
    def act(self, obs: dict[str, np.ndarray], active: np.ndarray | None = None) -> np.ndarray:
        """Actions (n_envs, 7) for a batch of observations (each value (n_envs, ...)).

        Only ``active`` slots (default: all) observe and act; inactive slots get NaN rows, which
        the caller must not send to an environment.
        """
        active = np.ones(self.n_envs, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        slots = [int(s) for s in np.flatnonzero(active)]
        for s in slots:
            self._observe(s, {k: obs[k][s] for k in self.observation_keys})
        need = [s for s in slots if not self._queue[s]]
        if need:
            chunk = self.predict_chunk(self._batch(need)).float().cpu().numpy()  # (B, T_pred, 7)
            if chunk.ndim != 3 or chunk.shape[0] != len(need) or chunk.shape[1] < self.n_action_steps:
                raise ValueError(
                    f"chunk predictor returned shape {chunk.shape}, expected ({len(need)}, >= {self.n_action_steps}, 7)"
                )
            for row, s in enumerate(need):
                self._queue[s].extend(chunk[row, : self.n_action_steps])
        actions = np.full((self.n_envs, keys.ACTION_DIM), np.nan)
        for s in slots:
            actions[s] = self._queue[s].popleft()
        return actions
