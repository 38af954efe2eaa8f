"""``PushDataModule``: a LeRobot v3 dataset on disk -> train/val windows, cached frames, stats.

``setup()`` validates the dataset (metadata, every parquet and mp4 header and timestamp, and every
stored value: finite, as wide as info.json declares, so that bad data is refused naming the file,
episode and frame before the first step), keeps the episodes of the requested skills, splits them
by episode (seeded, stratified by skill), decodes the cameras once into the frame cache at the
training resolution, and computes the normalization statistics on the training split. Configured
by ``conf/data/lerobot.yaml``.

``extra_roots`` adds more datasets of the same features (e.g. the policy-takeover recovery
demonstrations of ``upp-collect takeover.checkpoint=...``, DAgger-style): each is validated, filtered
and split the same way, the splits are concatenated and the statistics pooled over all of them.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import ConcatDataset, DataLoader, Dataset

from upp import keys
from upp.data.cache import FrameCache
from upp.data.checks import check_data_args
from upp.data.reader import LeRobotReader
from upp.data.sampler import EpochShuffleSampler, ResumableDataLoader, loader_generator
from upp.data.synthetic import resolve_tasks
from upp.data.windows import (
    LOW_DIM_KEYS,
    EpisodeTable,
    WindowDataset,
    collate_batch,
    episode_table,
    pooled_normalization_stats,
    select_episodes,
    split_episodes,
)

log = logging.getLogger(__name__)


def default_cache_dir(root: Path, cache_root: Path) -> Path:
    """``cache_root/<dataset name>-<hash of its absolute path>``: one folder per dataset."""
    digest = hashlib.sha1(str(Path(root).resolve()).encode()).hexdigest()[:8]
    return Path(cache_root) / f"{Path(root).name}-{digest}"


@dataclass
class _Source:
    """One dataset folder: its low-dim columns, episode table, frame caches and train/val episodes."""

    root: Path
    columns: dict[str, np.ndarray]
    table: EpisodeTable
    frames: dict[str, FrameCache]
    train: np.ndarray
    val: np.ndarray


def _windows(sources: list[_Source], split: str, n_obs_steps: int, horizon: int) -> Dataset | None:
    """The ``split`` ("train" / "val") windows of every source, concatenated (None: no episode)."""
    sets = [
        WindowDataset(s.columns, s.frames, s.table, getattr(s, split), n_obs_steps, horizon)
        for s in sources
        if len(getattr(s, split))
    ]
    if not sets:
        return None
    return sets[0] if len(sets) == 1 else ConcatDataset(sets)


class PushDataModule(L.LightningDataModule):
    """Train/val windows of a pushing dataset.

    Args:
        root: dataset folder (LeRobot v3.0).
        tasks: ``"all"``, one skill, or a list of skills (single-task baselines).
        val_fraction: share of each skill's episodes held out for validation.
        batch_size, num_workers: DataLoader settings.
        n_obs_steps, horizon: T_obs, T_pred.
        image_height, image_width: training resolution (frames are cached at it).
        seed: split seed and shuffling seed.
        cache_root: where frame caches live (one sub-folder per dataset).
        extra_roots: more dataset folders trained on together with ``root`` (same split rules).
        env_state_source: where ``ENV_STATE`` comes from instead of the dataset's column: a callable
            ``(reader, table_frames, cache_dir) -> (N, MAX_OBJECTS * 4)`` array, e.g. the poses a
            block detector sees in the table frames (``upp.perception.detections.DetectedEnvState``),
            so that an object-pose policy trains on what it will read camera-only. None: the column.
    """

    def __init__(
        self,
        root: str | Path,
        tasks: str | list[str] = "all",
        val_fraction: float = 0.1,
        batch_size: int = 32,
        num_workers: int = 4,
        n_obs_steps: int = 2,
        horizon: int = 16,
        image_height: int = 240,
        image_width: int = 320,
        seed: int = 0,
        cache_root: str | Path = "outputs/cache",
        extra_roots: Sequence[str | Path] = (),
        env_state_source: Callable[[LeRobotReader, FrameCache, Path], np.ndarray] | None = None,
    ) -> None:
        super().__init__()
        check_data_args(
            root=root,
            val_fraction=val_fraction,
            batch_size=batch_size,
            num_workers=num_workers,
            n_obs_steps=n_obs_steps,
            horizon=horizon,
            image_height=image_height,
            image_width=image_width,
            seed=seed,
        )
        self.root = Path(root)
        self.tasks = resolve_tasks(tasks)
        self.val_fraction = float(val_fraction)
        self.batch_size, self.num_workers, self.seed = batch_size, num_workers, seed
        self.n_obs_steps, self.horizon = n_obs_steps, horizon
        self.image_hw = (int(image_height), int(image_width))
        if isinstance(extra_roots, str | Path):
            raise TypeError(f"extra_roots must be a list of dataset folders, got {extra_roots!r}")
        self.extra_roots = [Path(r) for r in extra_roots]
        if len({p.resolve() for p in [self.root, *self.extra_roots]}) != 1 + len(self.extra_roots):
            raise ValueError(
                f"dataset folders must be distinct, got root={root} extra_roots={list(extra_roots)}"
            )
        if env_state_source is not None and not callable(env_state_source):
            raise TypeError(f"env_state_source must be callable or None, got {env_state_source!r}")
        self.env_state_source = env_state_source
        self.cache_root = Path(cache_root)
        self.cache_dir = default_cache_dir(self.root, self.cache_root)
        self.train_set: Dataset | None = None
        self.val_set: Dataset | None = None
        self._stats: dict[str, dict[str, torch.Tensor]] | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.train_set is not None:
            return
        sources = [self._load(self.root), *(self._load(root, need_val=False) for root in self.extra_roots)]
        self.train_set = _windows(sources, "train", self.n_obs_steps, self.horizon)
        self.val_set = _windows(sources, "val", self.n_obs_steps, self.horizon)
        self._stats = pooled_normalization_stats(
            [(s.columns, s.table, s.train) for s in sources], self.horizon
        )
        for s in sources:
            counts = {t: int(np.sum(np.array(s.table.tasks)[s.train] == t)) for t in self.tasks}
            log.info("%s: %d train episodes %s, %d val episodes", s.root, len(s.train), counts, len(s.val))
        log.info(
            "%d train windows, %d val windows",
            len(self.train_set),
            len(self.val_set) if self.val_set is not None else 0,
        )

    def _load(self, root: Path, need_val: bool = True) -> _Source:
        """Validate ``root``, keep the requested skills, split by episode, cache its frames.
        ``need_val``: refuse a ``val_fraction`` that leaves this dataset no validation episode."""
        reader = LeRobotReader(root)
        reader.validate()
        columns = reader.read_columns([*LOW_DIM_KEYS, keys.PROMPT])
        table = episode_table(reader, columns[keys.PROMPT], self.image_hw)
        chosen = select_episodes(table, self.tasks)
        if len(chosen) == 0:
            raise ValueError(
                f"{root} has no episodes of tasks {list(self.tasks)}; it has {reader.task_counts()}"
            )
        train, val = split_episodes(chosen, table.tasks, self.val_fraction, self.seed)
        if need_val and self.val_fraction > 0 and len(val) == 0:
            raise ValueError(
                f"val_fraction={self.val_fraction} leaves no validation episode out of {len(chosen)} in {root}"
            )
        cache_dir = default_cache_dir(root, self.cache_root)
        frames = {
            cam: FrameCache.build_or_load(reader, cam, *self.image_hw, cache_dir) for cam in keys.CAMERAS
        }
        if self.env_state_source is not None:
            env_state = np.asarray(
                self.env_state_source(reader, frames[keys.IMAGE_TABLE], cache_dir), dtype=np.float32
            )
            if env_state.shape != columns[keys.ENV_STATE].shape:
                raise ValueError(
                    f"env_state_source gave {env_state.shape} for {root}, expected "
                    f"{columns[keys.ENV_STATE].shape} (one row of {keys.ENV_STATE!r} per frame)"
                )
            columns[keys.ENV_STATE] = env_state
        return _Source(root, columns, table, frames, train, val)

    @property
    def stats(self) -> dict[str, dict[str, torch.Tensor]]:
        """Normalization statistics of the training split: key -> {min, max, mean, std} (D,)."""
        if self._stats is None:
            raise RuntimeError("PushDataModule.stats needs setup() first")
        return self._stats

    def _loader(self, dataset: Dataset, shuffle: bool) -> DataLoader:
        sampler = EpochShuffleSampler(len(dataset), seed=self.seed) if shuffle else None
        loader = ResumableDataLoader if shuffle else DataLoader  # training: resumable mid-epoch
        return loader(
            dataset,
            batch_size=self.batch_size,
            sampler=sampler,
            drop_last=shuffle and len(dataset) >= self.batch_size,
            num_workers=self.num_workers,
            collate_fn=collate_batch,
            persistent_workers=self.num_workers > 0,
            pin_memory=torch.cuda.is_available(),
            generator=loader_generator(self.seed + (0 if shuffle else 1)),  # leaves the global RNG alone
        )

    def train_dataloader(self) -> DataLoader:
        if self.train_set is None:
            raise RuntimeError("PushDataModule.train_dataloader needs setup() first")
        return self._loader(self.train_set, shuffle=True)

    def val_dataloader(self) -> DataLoader | list:
        if self.train_set is None:
            raise RuntimeError("PushDataModule.val_dataloader needs setup() first")
        return self._loader(self.val_set, shuffle=False) if self.val_set is not None else []
