"""Training windows over a LeRobot dataset: T_obs past observations and T_pred future actions.

A sample is a frame ``t`` of an episode of length ``L`` (every frame is a sample):

- observations at ``t - T_obs + 1 .. t`` (images, state, env state); indices before the episode's
  first frame repeat the first frame;
- actions ``a_t .. a_{t + T_pred - 1}``; indices past the last frame repeat the last action and are
  flagged in ``ACTION_IS_PAD`` (the loss ignores them);
- ``GOAL`` is the episode's prompt goal vector (``upp.prompt``), with the prompt pixels rescaled
  from the recorded prompt image size to the training resolution; ``GOAL_IMAGE`` is the episode's
  last table frame; ``TASK_INDEX`` indexes ``upp.prompt.TASKS``.

Batches are gathered with one fancy-indexed read per key (:meth:`WindowDataset.__getitems__`), so a
DataLoader should use :func:`collate_batch` as its ``collate_fn``. A batch is plain tensors in fresh
memory (:func:`gather_frames`), owned by its caller; a plain ``DataLoader`` moves them from its
workers.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from upp import keys
from upp.data.cache import FrameCache
from upp.data.reader import DatasetError, LeRobotReader
from upp.normalize import relative_to_state, summary_stats
from upp.prompt import TASKS, Prompt

LOW_DIM_KEYS: tuple[str, ...] = (keys.STATE, keys.ACTION, keys.ENV_STATE)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class EpisodeTable:
    """Per-episode facts the windows need, for the whole dataset (index = episode index), in the
    rows the windows index (control-rate rows when the dataset is resampled)."""

    starts: np.ndarray  # (E,) global row of each episode's first frame
    lengths: np.ndarray  # (E,)
    tasks: tuple[str, ...]  # (E,) skill names (a task string that maps to no skill: itself)
    goals: np.ndarray | None  # (E, 8) float32 goal vectors at the training resolution (None: no prompt)
    task_indices: np.ndarray  # (E,) int64 index into upp.prompt.TASKS (-1: no skill)


def prompt_image_size(
    reader: LeRobotReader, prompt_key: str = keys.PROMPT, table_key: str = keys.IMAGE_TABLE
) -> tuple[int, int]:
    """(width, height) of the image the prompt pixels refer to: ``features[prompt_key]["info"]`` if
    recorded, else the table camera's resolution."""
    info = reader.features.get(prompt_key, {}).get("info", {})
    if "image_width_px" in info and "image_height_px" in info:
        return int(info["image_width_px"]), int(info["image_height_px"])
    if table_key in reader.features:
        h, w = reader.features[table_key]["shape"][:2]
        return int(w), int(h)
    raise DatasetError(reader.root / "meta/info.json", f"cannot tell the prompt image size (no {table_key})")


def episode_table(reader: LeRobotReader, prompts_px: np.ndarray, image_hw: tuple[int, int]) -> EpisodeTable:
    """Goal vectors and task indices of every episode of upp's own layout; ``prompts_px`` is the
    (N, 4) prompt column."""
    starts = reader.episodes["dataset_from_index"].to_numpy().astype(np.int64)
    lengths = reader.episodes["length"].to_numpy().astype(np.int64)
    return build_episode_table(
        reader.root,
        starts,
        lengths,
        reader.episode_tasks(),
        np.asarray(prompts_px)[starts],
        prompt_image_size(reader),
        image_hw,
    )


def build_episode_table(
    root: Path,
    starts: np.ndarray,
    lengths: np.ndarray,
    skills: Sequence[str | None],
    prompts_px: np.ndarray | None,
    prompt_size: tuple[int, int] | None,
    image_hw: tuple[int, int],
    raw_tasks: Sequence[str] | None = None,
) -> EpisodeTable:
    """The :class:`EpisodeTable` of episodes at rows ``starts`` with ``lengths``, of skill
    ``skills[e]`` (None: the task string ``raw_tasks[e]`` maps to no skill; allowed only without
    prompts), and each episode's prompt ``prompts_px[e]`` (E, 4) on a ``prompt_size`` (w, h) image
    (None: the dataset has no prompt to read)."""
    train_size = (int(image_hw[1]), int(image_hw[0]))
    n = len(starts)
    goals = np.zeros((n, 8), np.float32) if prompts_px is not None else None
    task_indices = np.full(n, -1, np.int64)
    names = []
    for e, skill in enumerate(skills):
        if skill is None or skill not in TASKS:
            raw = raw_tasks[e] if raw_tasks is not None else skill
            if goals is not None:
                raise DatasetError(
                    Path(root) / "meta/tasks.parquet",
                    f"episode {e} has task {raw!r}; upp trains on the skills {list(TASKS)}",
                )
            names.append(str(raw))
            continue
        names.append(skill)
        task_indices[e] = TASKS.index(skill)
        if goals is None:
            continue
        u = prompts_px[e]
        try:
            prompt = Prompt(skill, (float(u[0]), float(u[1])), (float(u[2]), float(u[3])), prompt_size)
        except ValueError as err:
            raise DatasetError(Path(root) / "data", f"episode {e}: bad prompt {u.tolist()}: {err}") from err
        goals[e] = prompt.resized(train_size).goal_vector()
    return EpisodeTable(
        np.asarray(starts, np.int64), np.asarray(lengths, np.int64), tuple(names), goals, task_indices
    )


def select_episodes(names: Sequence[str], tasks: Sequence[str], keep_unmapped: bool = False) -> np.ndarray:
    """Indices of the episodes whose skill (``names[e]``, :attr:`EpisodeTable.tasks`) is in ``tasks``;
    with ``keep_unmapped`` also those whose task string maps to no skill (``data.tasks=all`` for a
    policy that reads no prompt)."""
    wanted = set(tasks)
    return np.array(
        [e for e, t in enumerate(names) if t in wanted or (keep_unmapped and t not in TASKS)], dtype=np.int64
    )


def split_episodes(
    episodes: np.ndarray, tasks: Sequence[str], val_fraction: float, seed: int, at_least_one: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Seeded train/val split by episode, stratified by task: each task gives
    ``round(val_fraction * n_task)`` of its episodes to validation (at least one when
    ``val_fraction > 0`` and the task has two or more). With ``at_least_one`` a split that would
    leave no validation episode although ``val_fraction > 0`` and there are two or more episodes
    (a small dataset, one episode per task) moves one seeded training episode of the largest task
    to validation. Returns sorted (train, val) indices."""
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    rng = np.random.default_rng(seed)
    train, val = [], []
    by_task: dict[str, list[int]] = {}
    for e in episodes:
        by_task.setdefault(tasks[int(e)], []).append(int(e))
    for task in sorted(by_task):
        eps = rng.permutation(by_task[task])
        n_val = round(val_fraction * len(eps))
        if val_fraction > 0 and len(eps) >= 2:
            n_val = max(n_val, 1)
        n_val = min(n_val, len(eps) - 1)
        val.extend(eps[:n_val].tolist())
        train.extend(eps[n_val:].tolist())
    if at_least_one and val_fraction > 0 and not val and len(train) >= 2:
        largest = max(sorted(by_task), key=lambda t: len(by_task[t]))
        moved = int(rng.choice(by_task[largest]))
        train.remove(moved)
        val.append(moved)
        log.warning(
            "val_fraction=%s gives no task a validation episode (%d episodes); episode %d (%s) validates",
            val_fraction,
            len(train) + 1,
            moved,
            largest,
        )
    return np.array(sorted(train), dtype=np.int64), np.array(sorted(val), dtype=np.int64)


def normalization_stats(
    arrays: Mapping[str, np.ndarray], table: EpisodeTable, episodes: np.ndarray, horizon: int | None = None
) -> dict:
    """``{key: {min, max, mean, std}}`` (float32 tensors of shape (D,)) over every frame of
    ``episodes``, for the low-dimensional keys; with ``horizon`` (T_pred) also
    ``keys.ACTION_RELATIVE``: the chunk-relative actions of every window (un-padded steps only)."""
    return pooled_normalization_stats([(arrays, table, episodes)], horizon)


def pooled_normalization_stats(
    parts: Sequence[tuple[Mapping[str, np.ndarray], EpisodeTable, np.ndarray]], horizon: int | None = None
) -> dict:
    """:func:`normalization_stats` over the union of several datasets' ``(arrays, table, episodes)``,
    for the low-dimensional keys of the first (every part must hold them)."""
    present = [k for k in LOW_DIM_KEYS if parts and k in parts[0][0]]
    per_key: dict[str, list[np.ndarray]] = {key: [] for key in present}
    chunks = []
    for arrays, table, episodes in parts:
        missing = [k for k in present if k not in arrays]
        if missing:
            raise KeyError(f"datasets trained on together must share their features; one lacks {missing}")
        if len(episodes) == 0:
            continue
        rows = np.concatenate(
            [np.arange(table.starts[e], table.starts[e] + table.lengths[e]) for e in episodes]
        )
        for key in present:
            per_key[key].append(np.asarray(arrays[key][rows]))
        if horizon is not None:
            state = torch.from_numpy(np.asarray(arrays[keys.STATE], dtype=np.float64))
            action = torch.from_numpy(np.asarray(arrays[keys.ACTION], dtype=np.float64))
            for e in episodes:
                s, n = int(table.starts[e]), int(table.lengths[e])
                for k in range(min(horizon, n)):  # a_{t+k} - q_t for every t with t + k inside the episode
                    now = state[s : s + n - k]
                    chunks.append(relative_to_state(action[s + k : s + n, None], now)[:, 0])
    if not present or not per_key[present[0]]:
        raise ValueError("normalization statistics need at least one episode")
    out = {key: summary_stats(torch.from_numpy(np.concatenate(v))) for key, v in per_key.items()}
    if horizon is not None:
        out[keys.ACTION_RELATIVE] = summary_stats(torch.cat(chunks))
    return out


class WindowDataset(Dataset):
    """Windows over the frames of ``episodes`` (see the module docstring for their content).

    Args:
        arrays: (N, D) arrays of every frame of the dataset for ``LOW_DIM_KEYS`` (``keys.ENV_STATE``
            optional: left out of the batches when absent).
        frames: camera key -> :class:`FrameCache` (N_src, 3, H, W) at the training resolution; any
            subset of ``keys.CAMERAS`` (the table camera also gives ``keys.GOAL_IMAGE``).
        table: the dataset's :class:`EpisodeTable` (``goals`` None: no ``keys.GOAL`` in batches).
        episodes: the episode indices this dataset draws from (a split, a task subset).
        n_obs_steps, horizon: T_obs and T_pred.
        frame_rows: (N,) the cache row of each row of ``arrays`` (a resampled timeline,
            ``upp.data.resample``); None: the same rows.
        goal_rows: (E,) the cache row of each episode's goal image; None: its last row.
    """

    def __init__(
        self,
        arrays: Mapping[str, np.ndarray],
        frames: Mapping[str, FrameCache],
        table: EpisodeTable,
        episodes: np.ndarray,
        n_obs_steps: int,
        horizon: int,
        frame_rows: np.ndarray | None = None,
        goal_rows: np.ndarray | None = None,
    ) -> None:
        if n_obs_steps < 1 or horizon < 1:
            raise ValueError(f"n_obs_steps and horizon must be >= 1, got {n_obs_steps}, {horizon}")
        if len(episodes) == 0:
            raise ValueError("a window dataset needs at least one episode")
        missing = [k for k in (keys.STATE, keys.ACTION) if k not in arrays]
        if missing:
            raise KeyError(f"window dataset is missing {missing}")
        unknown = sorted(set(frames) - set(keys.CAMERAS))
        if unknown:
            raise KeyError(f"frames must be among {list(keys.CAMERAS)}, got {unknown}")
        self.arrays = {
            k: np.ascontiguousarray(arrays[k], dtype=np.float32) for k in LOW_DIM_KEYS if k in arrays
        }
        self.frames = dict(frames)
        self.table, self.episodes = table, np.asarray(episodes, dtype=np.int64)
        self.n_obs_steps, self.horizon = n_obs_steps, horizon
        n = len(self.arrays[keys.STATE])
        self.frame_rows = (
            np.arange(n, dtype=np.int64) if frame_rows is None else np.asarray(frame_rows, np.int64)
        )
        if len(self.frame_rows) != n:
            raise ValueError(f"frame_rows must have one row per frame ({n}), got {len(self.frame_rows)}")
        last = table.starts + table.lengths - 1
        self.goal_rows = self.frame_rows[last] if goal_rows is None else np.asarray(goal_rows, np.int64)
        lengths = table.lengths[self.episodes]
        self._sample_episode = np.repeat(self.episodes, lengths)  # (M,)
        self._sample_t = np.concatenate([np.arange(n) for n in lengths])  # (M,)

    def __len__(self) -> int:
        return len(self._sample_t)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        # Not in shared memory: a DataLoader collates single samples into a new batch anyway.
        return {k: v[0] for k, v in self._batch([i], shared=False).items()}

    def __getitems__(self, indices: Sequence[int]) -> dict[str, torch.Tensor]:
        """A whole batch at once (the DataLoader calls this with a batch's indices): new tensors,
        the images gathered straight from the frame cache (:func:`gather_frames`), in shared
        memory when called in a DataLoader worker."""
        return self._batch(indices, shared=torch.utils.data.get_worker_info() is not None)

    def _batch(self, indices: Sequence[int], shared: bool) -> dict[str, torch.Tensor]:
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size and (idx.min() < -len(self) or idx.max() >= len(self)):
            raise IndexError(f"sample index out of range [0, {len(self)}): {idx.tolist()[:8]}")
        ep = self._sample_episode[idx]  # (B,)
        t = self._sample_t[idx]  # (B,)
        start, length = self.table.starts[ep], self.table.lengths[ep]
        obs_t = np.clip(t[:, None] + np.arange(1 - self.n_obs_steps, 1), 0, None)  # (B, T_obs)
        obs_rows = start[:, None] + obs_t
        act_t = t[:, None] + np.arange(self.horizon)  # (B, T_pred)
        act_pad = act_t >= length[:, None]
        act_rows = start[:, None] + np.minimum(act_t, length[:, None] - 1)
        b, t_obs = len(idx), self.n_obs_steps
        out: dict[str, torch.Tensor] = {}
        image_rows = np.ravel(self.frame_rows[obs_rows])
        for cam, cache in self.frames.items():  # (B, T_obs, 3, H, W)
            out[cam] = gather_frames(cache, image_rows, (b, t_obs), shared)
        if keys.IMAGE_TABLE in self.frames:  # (B, 3, H, W) the goal image
            out[keys.GOAL_IMAGE] = gather_frames(
                self.frames[keys.IMAGE_TABLE], self.goal_rows[ep], (b,), shared
            )
        out[keys.STATE] = torch.from_numpy(self.arrays[keys.STATE][obs_rows])  # (B, T_obs, 7)
        if keys.ENV_STATE in self.arrays:
            out[keys.ENV_STATE] = torch.from_numpy(self.arrays[keys.ENV_STATE][obs_rows])  # (B, T_obs, E)
            out[keys.ENV_STATE_START] = torch.from_numpy(self.arrays[keys.ENV_STATE][start])  # (B, E)
        if self.table.goals is not None:
            out[keys.GOAL] = torch.from_numpy(self.table.goals[ep])  # (B, 8)
        out[keys.ACTION] = torch.from_numpy(self.arrays[keys.ACTION][act_rows])  # (B, T_pred, 7)
        out[keys.ACTION_IS_PAD] = torch.from_numpy(act_pad)  # (B, T_pred)
        out[keys.TASK_INDEX] = torch.from_numpy(self.table.task_indices[ep])  # (B,)
        return out


def gather_frames(
    cache: FrameCache, rows: np.ndarray, lead: tuple[int, ...], shared: bool = False
) -> torch.Tensor:
    """``cache[rows]`` (uint8) shaped ``(*lead, 3, H, W)`` in a new tensor, written by one
    ``np.take``: the only copy of the frames. ``mode="clip"`` because numpy buffers the output of a
    ``take`` with ``mode="raise"`` (a second copy, double the time); ``rows`` are in range.

    ``shared``: the tensor is made in shared memory, as ``default_collate`` makes a DataLoader
    worker's batches: the DataLoader would otherwise copy it there to send it (worker CPU per
    240x320 batch of 32: 44-49 ms against 50-56, ``scripts/bench_data.py``, 2 loaded cores)."""
    shape = (*lead, *cache.shape[1:])
    if shared:
        storage = torch.UntypedStorage._new_shared(int(np.prod(shape)))
        out = torch.empty(0, dtype=torch.uint8).set_(storage).view(shape)
    else:
        out = torch.empty(shape, dtype=torch.uint8)
    np.take(cache.array, rows, axis=0, out=out.numpy().reshape(len(rows), *cache.shape[1:]), mode="clip")
    return out


def collate_batch(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """``collate_fn`` for :class:`WindowDataset`: its ``__getitems__`` already returns a batch."""
    if isinstance(batch, list):  # a sampler that yields single indices to a plain Dataset
        return torch.utils.data.default_collate(batch)
    return batch
