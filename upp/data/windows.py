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
DataLoader should use :func:`collate_batch` as its ``collate_fn``. The images of a batch are the
only large copy: they are written once, into reused buffers (:class:`BufferPool` in the main
process, :class:`SharedBufferRing` in a DataLoader worker, whose shared memory the main process
maps without copying), and a buffer is reused only once nothing references its last batch.
"""

from __future__ import annotations

import os
import secrets
import sys
import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from torch.utils.data import Dataset

from upp import keys
from upp.data.cache import FrameCache
from upp.data.reader import DatasetError, LeRobotReader
from upp.normalize import relative_to_state, summary_stats
from upp.prompt import TASKS, Prompt

LOW_DIM_KEYS: tuple[str, ...] = (keys.STATE, keys.ACTION, keys.ENV_STATE)


@dataclass(frozen=True)
class EpisodeTable:
    """Per-episode facts the windows need, for the whole dataset (index = episode index)."""

    starts: np.ndarray  # (E,) global index of each episode's first frame
    lengths: np.ndarray  # (E,)
    tasks: tuple[str, ...]  # (E,) task strings
    goals: np.ndarray  # (E, 8) float32 goal vectors at the training resolution
    task_indices: np.ndarray  # (E,) int64 index into upp.prompt.TASKS


def prompt_image_size(reader: LeRobotReader) -> tuple[int, int]:
    """(width, height) of the image the prompt pixels refer to: ``features[PROMPT]["info"]`` if
    recorded, else the table camera's resolution."""
    info = reader.features.get(keys.PROMPT, {}).get("info", {})
    if "image_width_px" in info and "image_height_px" in info:
        return int(info["image_width_px"]), int(info["image_height_px"])
    if keys.IMAGE_TABLE in reader.features:
        h, w = reader.features[keys.IMAGE_TABLE]["shape"][:2]
        return int(w), int(h)
    raise DatasetError(
        reader.root / "meta/info.json", f"cannot tell the prompt image size (no {keys.IMAGE_TABLE})"
    )


def episode_table(reader: LeRobotReader, prompts_px: np.ndarray, image_hw: tuple[int, int]) -> EpisodeTable:
    """Goal vectors and task indices of every episode; ``prompts_px`` is the (N, 4) prompt column."""
    starts = reader.episodes["dataset_from_index"].to_numpy().astype(np.int64)
    lengths = reader.episodes["length"].to_numpy().astype(np.int64)
    tasks = tuple(reader.episode_tasks())
    size = prompt_image_size(reader)
    train_size = (int(image_hw[1]), int(image_hw[0]))
    goals = np.zeros((len(starts), 8), np.float32)
    task_indices = np.zeros(len(starts), np.int64)
    for e, (start, task) in enumerate(zip(starts, tasks, strict=True)):
        if task not in TASKS:
            raise DatasetError(
                reader.root / "meta/tasks.parquet",
                f"episode {e} has task {task!r}; upp trains on the skills {list(TASKS)}",
            )
        u = prompts_px[start]
        try:
            prompt = Prompt(task, (float(u[0]), float(u[1])), (float(u[2]), float(u[3])), size)
        except ValueError as err:
            raise DatasetError(reader.root / "data", f"episode {e}: bad prompt {u.tolist()}: {err}") from err
        goals[e] = prompt.resized(train_size).goal_vector()
        task_indices[e] = TASKS.index(task)
    return EpisodeTable(starts, lengths, tasks, goals, task_indices)


def select_episodes(table: EpisodeTable, tasks: Sequence[str]) -> np.ndarray:
    """Indices of the episodes whose task is in ``tasks``."""
    return np.array([e for e, t in enumerate(table.tasks) if t in set(tasks)], dtype=np.int64)


def split_episodes(
    episodes: np.ndarray, tasks: Sequence[str], val_fraction: float, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Seeded train/val split by episode, stratified by task: each task gives
    ``round(val_fraction * n_task)`` of its episodes to validation (at least one when
    ``val_fraction > 0`` and the task has two or more). Returns sorted (train, val) indices."""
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
    return np.array(sorted(train), dtype=np.int64), np.array(sorted(val), dtype=np.int64)


def normalization_stats(
    arrays: Mapping[str, np.ndarray], table: EpisodeTable, episodes: np.ndarray, horizon: int | None = None
) -> dict:
    """``{key: {min, max, mean, std}}`` (float32 tensors of shape (D,)) over every frame of
    ``episodes``, for the low-dimensional keys; with ``horizon`` (T_pred) also
    ``keys.ACTION_RELATIVE``: the chunk-relative actions of every window (un-padded steps only)."""
    rows = np.concatenate([np.arange(table.starts[e], table.starts[e] + table.lengths[e]) for e in episodes])
    out = {key: summary_stats(torch.from_numpy(np.asarray(arrays[key][rows]))) for key in LOW_DIM_KEYS}
    if horizon is not None:
        state = torch.from_numpy(np.asarray(arrays[keys.STATE], dtype=np.float64))
        action = torch.from_numpy(np.asarray(arrays[keys.ACTION], dtype=np.float64))
        chunks = []
        for e in episodes:
            s, n = int(table.starts[e]), int(table.lengths[e])
            for k in range(min(horizon, n)):  # a_{t+k} - q_t for every t with t + k inside the episode
                now = state[s : s + n - k]
                chunks.append(relative_to_state(action[s + k : s + n, None], now)[:, 0])
        out[keys.ACTION_RELATIVE] = summary_stats(torch.cat(chunks))
    return out


class WindowDataset(Dataset):
    """Windows over the frames of ``episodes`` (see the module docstring for their content).

    Args:
        arrays: (N, D) arrays of every frame of the dataset for ``LOW_DIM_KEYS``.
        frames: camera key -> :class:`FrameCache` (N, 3, H, W) at the training resolution.
        table: the dataset's :class:`EpisodeTable`.
        episodes: the episode indices this dataset draws from (a split, a task subset).
        n_obs_steps, horizon: T_obs and T_pred.
    """

    def __init__(
        self,
        arrays: Mapping[str, np.ndarray],
        frames: Mapping[str, FrameCache],
        table: EpisodeTable,
        episodes: np.ndarray,
        n_obs_steps: int,
        horizon: int,
    ) -> None:
        if n_obs_steps < 1 or horizon < 1:
            raise ValueError(f"n_obs_steps and horizon must be >= 1, got {n_obs_steps}, {horizon}")
        if len(episodes) == 0:
            raise ValueError("a window dataset needs at least one episode")
        missing = [k for k in (*LOW_DIM_KEYS,) if k not in arrays] + [
            k for k in keys.CAMERAS if k not in frames
        ]
        if missing:
            raise KeyError(f"window dataset is missing {missing}")
        self.arrays = {k: np.ascontiguousarray(arrays[k], dtype=np.float32) for k in LOW_DIM_KEYS}
        self.frames = dict(frames)
        self.table, self.episodes = table, np.asarray(episodes, dtype=np.int64)
        self.n_obs_steps, self.horizon = n_obs_steps, horizon
        lengths = table.lengths[self.episodes]
        self._sample_episode = np.repeat(self.episodes, lengths)  # (M,)
        self._sample_t = np.concatenate([np.arange(n) for n in lengths])  # (M,)
        self._pool = BufferPool()  # main process
        self._ring: SharedBufferRing | None = None  # DataLoader worker, made in the worker

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_pool": BufferPool(), "_ring": None}  # buffers stay with their process

    def __len__(self) -> int:
        return len(self._sample_t)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        batch = self._batch([i], FRESH_BUFFERS)
        return {k: v[0] for k, v in batch.items()}

    def __getitems__(self, indices: Sequence[int]) -> dict[str, torch.Tensor | LeasedFrames | SentByValue]:
        """A whole batch at once (the DataLoader calls this with a batch's indices).

        In the main process the images land in reused buffers (:class:`BufferPool`); in a
        DataLoader worker they land in the worker's :class:`SharedBufferRing` and are returned as
        :class:`LeasedFrames` and the small tensors as :class:`SentByValue`: both reach the main
        process as plain tensors."""
        if torch.utils.data.get_worker_info() is None:
            return self._batch(indices, self._pool)
        if self._ring is None or self._ring.pid != os.getpid():  # a forked worker makes its own
            self._ring = SharedBufferRing()
        batch = self._batch(indices, self._ring)
        return {k: SentByValue(v) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}

    def _batch(self, indices: Sequence[int], buffers: ImageBuffers) -> dict:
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
        last_rows = start + length - 1  # (B,) the goal image
        b, t_obs = len(idx), self.n_obs_steps
        out: dict = {}
        for cam in keys.CAMERAS:  # (B, T_obs, 3, H, W)
            out[cam] = _gather(self.frames[cam], np.ravel(obs_rows), (b, t_obs), buffers)
        table = self.frames[keys.IMAGE_TABLE]
        out[keys.GOAL_IMAGE] = _gather(table, last_rows, (b,), buffers)  # (B, 3, H, W)
        out[keys.STATE] = torch.from_numpy(self.arrays[keys.STATE][obs_rows])  # (B, T_obs, 7)
        out[keys.ENV_STATE] = torch.from_numpy(self.arrays[keys.ENV_STATE][obs_rows])  # (B, T_obs, E)
        out[keys.GOAL] = torch.from_numpy(self.table.goals[ep])  # (B, 8)
        out[keys.ACTION] = torch.from_numpy(self.arrays[keys.ACTION][act_rows])  # (B, T_pred, 7)
        out[keys.ACTION_IS_PAD] = torch.from_numpy(act_pad)  # (B, T_pred)
        out[keys.TASK_INDEX] = torch.from_numpy(self.table.task_indices[ep])  # (B,)
        return out


class ImageBuffers(Protocol):
    """Where a batch's images are written (see :func:`_gather`)."""

    def take(self, shape: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor | LeasedFrames]:
        """A uint8 tensor of ``shape`` to write into, and the value the batch holds for it."""
        ...


class FreshBuffers:
    """New memory for every batch (single samples: ``WindowDataset.__getitem__``)."""

    def take(self, shape: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        out = torch.empty(shape, dtype=torch.uint8)
        return out, out


FRESH_BUFFERS = FreshBuffers()


class BufferPool:
    """Image batch buffers of the main process, reused once nothing references them any more.

    Why: writing into fresh memory costs a page fault per 4 kB, about half the time of a batch
    gather; reusing a buffer avoids it. A buffer is handed out again only when its CPython
    reference count shows that no tensor, view or storage made from it is alive (a tensor made by
    ``torch.from_numpy`` holds a reference to the array), so a caller never sees its batch
    overwritten.
    """

    def __init__(self, per_shape: int = 6) -> None:
        self.per_shape = per_shape
        self._buffers: dict[tuple[int, ...], list[np.ndarray]] = {}

    def get(self, shape: tuple[int, ...]) -> np.ndarray:
        pool = self._buffers.setdefault(tuple(shape), [])
        for buf in pool:
            if sys.getrefcount(buf) == 3:  # held only by the pool, this loop and getrefcount
                return buf
        buf = np.empty(shape, dtype=np.uint8)
        if len(pool) < self.per_shape:
            pool.append(buf)
        return buf

    def take(self, shape: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        out = torch.from_numpy(self.get(shape))
        return out, out


class SharedBufferRing:
    """Shared-memory image buffers of one DataLoader worker, reused once the main process has
    dropped every tensor made from them.

    Why: a worker's batch must be in shared memory to reach the main process without a copy, but
    fresh shared memory costs a page fault (and the kernel zeroing the page) per 4 kB, and passing
    a file descriptor per tensor and mapping it costs the main process as much as a gather. So
    each buffer (slot) is created once, its storage reaches the main process once (which keeps it
    mapped, :data:`_MAPPED`), and later batches name only the slot. Measured (240x320, T_obs 2,
    batch 32, 2 cores): CPU per batch 40 ms -> 6.5 ms in the worker, 7.5 ms -> 0.9 ms in the main
    process.

    Hand-back: a slot given to the main process is leased, its flag in a small shared array is 1,
    until the main process's last tensor over it is freed; a finalizer there (:func:`_lease`) then
    sets it back to 0. The worker writes only into slots whose flag is 0, so a batch is never
    overwritten while referenced; when all ``per_shape`` slots of a shape are out (a consumer
    holding many batches) it uses fresh shared memory, so it never waits. The flag goes 0 -> 1
    only in the worker and 1 -> 0 only in the main process, which got the batch through a pipe
    after the worker wrote it (a system call: the image writes are visible first).
    """

    def __init__(self, per_shape: int = 12, capacity: int = 64) -> None:
        self.per_shape, self.pid = per_shape, os.getpid()
        self.token = (self.pid, secrets.token_hex(8))  # names this ring in the main process
        self.flags = torch.zeros(capacity, dtype=torch.uint8).share_memory_()  # (capacity,) 1 = leased
        self._flags = self.flags.numpy()  # the same memory, for fast scalar access
        self._buffers: list[torch.Tensor] = []  # slot -> shared uint8 tensor
        self._slots: dict[tuple[int, ...], list[int]] = {}  # shape -> its slots
        self._sent: set[int] = set()  # slots whose storage the main process has been sent

    def take(self, shape: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor | LeasedFrames]:
        slots = self._slots.setdefault(tuple(shape), [])
        free = [s for s in slots if self._flags[s] == 0]
        if free:
            slot = free[0]
        elif len(slots) < self.per_shape and len(self._buffers) < len(self.flags):
            slot = len(self._buffers)
            self._buffers.append(_new_shared(shape))
            slots.append(slot)
        else:
            out = _new_shared(shape)
            return out, out
        self._flags[slot] = 1
        return self._buffers[slot], LeasedFrames(self, slot)

    def lease_args(self, slot: int) -> tuple:
        """What a lease of ``slot`` pickles into: the storages only the first time (pickling runs
        in the worker's queue thread, in the order the main process unpickles)."""
        if slot in self._sent:
            return (self.token, slot, None, None)
        self._sent.add(slot)
        return (self.token, slot, self._buffers[slot], self.flags)


class LeasedFrames:
    """A worker's batch images in slot ``slot`` of its :class:`SharedBufferRing`. Pickled to the
    main process (by the DataLoader) it becomes a plain uint8 tensor over the same shared memory,
    whose release hands the slot back to the worker."""

    __slots__ = ("ring", "slot")

    def __init__(self, ring: SharedBufferRing, slot: int) -> None:
        self.ring, self.slot = ring, slot

    @property
    def tensor(self) -> torch.Tensor:
        """The images, for code that reads the batch inside the worker."""
        return self.ring._buffers[self.slot]

    def __reduce__(self) -> tuple:
        return _lease, self.ring.lease_args(self.slot)


class SentByValue:
    """A small tensor that a worker sends as bytes in the pickle. Why: the DataLoader would move it
    into new shared memory and pass a file descriptor (over a socket) per tensor, which costs more
    than the bytes for tensors of a few kB."""

    __slots__ = ("tensor",)

    def __init__(self, tensor: torch.Tensor) -> None:
        self.tensor = tensor

    def __reduce__(self) -> tuple:
        return torch.from_numpy, (self.tensor.numpy(),)


# Main process: ring token -> (flags, slot -> mapped tensor) of the worker rings that sent batches.
_MAPPED: dict[tuple[int, str], tuple[torch.Tensor, dict[int, torch.Tensor]]] = {}


def _lease(
    token: tuple[int, str], slot: int, tensor: torch.Tensor | None, flags: torch.Tensor | None
) -> torch.Tensor:
    """Unpickling :class:`LeasedFrames` in the main process: slot ``slot`` of ring ``token`` (its
    storage and the ring's flags come with the slot's first lease, and stay mapped) as a tensor
    that holds a numpy array over the slot (``torch.from_numpy``), so that the array dies with the
    last tensor, view or storage made from it; its finalizer then marks the slot free. The
    finalizer acts only in the process that unpickled the batch (not in a forked child, nor at
    exit)."""
    if tensor is not None:
        if token not in _MAPPED:
            _forget_exited_workers()
            _MAPPED[token] = (flags, {})
        _MAPPED[token][1][slot] = tensor
    ring_flags, mapped = _MAPPED.get(token, (None, {}))
    if slot not in mapped:
        raise RuntimeError(
            f"a batch names slot {slot} of worker ring {token}, whose storage this process "
            f"(pid {os.getpid()}) never received: worker batches must be unpickled by one process, in order"
        )
    array = mapped[slot].numpy()
    out = torch.from_numpy(array)
    weakref.finalize(array, _hand_back, ring_flags, slot, os.getpid()).atexit = False
    return out


def _forget_exited_workers() -> None:
    """Unmap the rings of workers that have exited (slots still leased stay mapped by their
    tensors until released)."""
    for token in list(_MAPPED):
        try:
            os.kill(token[0], 0)  # signal 0: only asks whether the process exists
        except (ProcessLookupError, PermissionError):  # gone (or its pid reused by another user)
            del _MAPPED[token]


def _new_shared(shape: tuple[int, ...]) -> torch.Tensor:
    """An uninitialized uint8 tensor in shared memory (no copy, unlike ``share_memory_``)."""
    storage = torch.UntypedStorage._new_shared(int(np.prod(shape)))
    return torch.empty(0, dtype=torch.uint8).set_(storage).view(shape)


def _hand_back(flags: torch.Tensor, slot: int, pid: int) -> None:
    if os.getpid() == pid:
        flags[slot] = 0


def _gather(
    cache: FrameCache, rows: np.ndarray, lead: tuple[int, ...], buffers: ImageBuffers
) -> torch.Tensor | LeasedFrames:
    """``cache[rows]`` (uint8) shaped ``(*lead, 3, H, W)``, written straight into a buffer from
    ``buffers``: the only copy of the frames. ``mode="clip"`` because numpy buffers the output of a
    ``take`` with ``mode="raise"`` (a second copy, double the time); ``rows`` are in range."""
    out, value = buffers.take((*lead, *cache.shape[1:]))
    np.take(cache.array, rows, axis=0, out=out.numpy().reshape(len(rows), *cache.shape[1:]), mode="clip")
    return value


def collate_batch(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """``collate_fn`` for :class:`WindowDataset`: its ``__getitems__`` already returns a batch (in
    a worker, one that turns into tensors on its way to the main process)."""
    if isinstance(batch, list):  # a sampler that yields single indices to a plain Dataset
        return torch.utils.data.default_collate(batch)
    return batch
