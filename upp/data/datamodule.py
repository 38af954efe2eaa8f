"""``PushDataModule``: a LeRobot v3 dataset on disk -> train/val windows, cached frames, stats.

``setup()`` validates the dataset (metadata, every parquet and mp4 header and timestamp), keeps
the episodes of the requested skills, splits them by episode (seeded, stratified by skill),
decodes the cameras once into the frame cache at the training resolution, and computes the
normalization statistics on the training split. Configured by ``conf/data/lerobot.yaml``.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader

from upp import keys
from upp.data.cache import FrameCache
from upp.data.reader import LeRobotReader
from upp.data.sampler import EpochShuffleSampler, loader_generator
from upp.data.synthetic import resolve_tasks
from upp.data.windows import (
    LOW_DIM_KEYS,
    WindowDataset,
    collate_batch,
    episode_table,
    normalization_stats,
    select_episodes,
    split_episodes,
)

log = logging.getLogger(__name__)


def default_cache_dir(root: Path, cache_root: Path) -> Path:
    """``cache_root/<dataset name>-<hash of its absolute path>``: one folder per dataset."""
    digest = hashlib.sha1(str(Path(root).resolve()).encode()).hexdigest()[:8]
    return Path(cache_root) / f"{Path(root).name}-{digest}"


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
    ) -> None:
        super().__init__()
        if batch_size < 1 or num_workers < 0:
            raise ValueError(f"batch_size must be >= 1 and num_workers >= 0, got {batch_size}, {num_workers}")
        self.root = Path(root)
        self.tasks = resolve_tasks(tasks)
        self.val_fraction = float(val_fraction)
        self.batch_size, self.num_workers, self.seed = batch_size, num_workers, seed
        self.n_obs_steps, self.horizon = n_obs_steps, horizon
        self.image_hw = (int(image_height), int(image_width))
        self.cache_dir = default_cache_dir(self.root, Path(cache_root))
        self.train_set: WindowDataset | None = None
        self.val_set: WindowDataset | None = None
        self._stats: dict[str, dict[str, torch.Tensor]] | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.train_set is not None:
            return
        reader = LeRobotReader(self.root)
        reader.validate()
        columns = reader.read_columns([*LOW_DIM_KEYS, keys.PROMPT])
        table = episode_table(reader, columns[keys.PROMPT], self.image_hw)
        chosen = select_episodes(table, self.tasks)
        if len(chosen) == 0:
            raise ValueError(
                f"{self.root} has no episodes of tasks {list(self.tasks)}; it has {reader.task_counts()}"
            )
        train, val = split_episodes(chosen, table.tasks, self.val_fraction, self.seed)
        if self.val_fraction > 0 and len(val) == 0:
            raise ValueError(
                f"val_fraction={self.val_fraction} leaves no validation episode out of {len(chosen)}"
            )
        frames = {
            cam: FrameCache.build_or_load(reader, cam, *self.image_hw, self.cache_dir) for cam in keys.CAMERAS
        }
        shape = dict(n_obs_steps=self.n_obs_steps, horizon=self.horizon)
        self.train_set = WindowDataset(columns, frames, table, train, **shape)
        self.val_set = WindowDataset(columns, frames, table, val, **shape) if len(val) else None
        self._stats = normalization_stats(columns, table, train, self.horizon)
        counts = {t: int(np.sum(np.array(table.tasks)[train] == t)) for t in self.tasks}
        log.info(
            "%s: %d train episodes %s (%d windows), %d val episodes",
            self.root,
            len(train),
            counts,
            len(self.train_set),
            len(val),
        )

    @property
    def stats(self) -> dict[str, dict[str, torch.Tensor]]:
        """Normalization statistics of the training split: key -> {min, max, mean, std} (D,)."""
        if self._stats is None:
            raise RuntimeError("PushDataModule.stats needs setup() first")
        return self._stats

    def _loader(self, dataset: WindowDataset, shuffle: bool) -> DataLoader:
        sampler = EpochShuffleSampler(len(dataset), seed=self.seed) if shuffle else None
        return DataLoader(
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
