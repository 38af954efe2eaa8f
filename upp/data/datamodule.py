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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import ConcatDataset, DataLoader, Dataset

from upp import keys
from upp.data.cache import FrameCache
from upp.data.checks import check_data_args
from upp.data.feature_map import FeatureMap, as_feature_map
from upp.data.plan import Needs, ReadPlan, plan_reading
from upp.data.reader import LeRobotReader
from upp.data.resample import Timeline, control_timeline, interpolate
from upp.data.sampler import EpochShuffleSampler, ResumableDataLoader, loader_generator
from upp.data.synthetic import resolve_tasks
from upp.data.windows import (
    EpisodeTable,
    WindowDataset,
    build_episode_table,
    collate_batch,
    pooled_normalization_stats,
    prompt_image_size,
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
    timeline: Timeline


_INTERPOLATION = {keys.STATE: "pose", keys.ACTION: "pose", keys.ENV_STATE: "objects"}


def _windows(sources: list[_Source], split: str, n_obs_steps: int, horizon: int) -> Dataset | None:
    """The ``split`` ("train" / "val") windows of every source, concatenated (None: no episode)."""
    sets = [
        WindowDataset(
            s.columns,
            s.frames,
            s.table,
            getattr(s, split),
            n_obs_steps,
            horizon,
            frame_rows=None if s.timeline.identity else s.timeline.image_rows,
            goal_rows=None if s.timeline.identity else s.timeline.source_last_rows,
        )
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
            ``(reader, table_frames, cache_dir) -> (N, MAX_OBJECTS * 4)`` array (one row per frame
            of the dataset, at its own fps), e.g. the poses a block detector sees in the table
            frames (``upp.perception.detections.DetectedEnvState``), so that an object-pose policy
            trains on what it will read camera-only. None: the column.
        features: the dataset feature map (``conf/data/features``, :mod:`upp.data.feature_map`):
            which dataset keys hold upp's inputs, task-string rules, resampling.

    What a policy reads (:class:`~upp.data.plan.Needs`, set with :meth:`require` before
    ``setup``; ``upp.train`` does) decides which inputs must be there: without it the module reads
    whatever is mapped and present. A dataset at another frame rate is read on the 10 Hz control
    timeline (``upp.data.resample``).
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
        features: FeatureMap | Mapping | None = None,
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
        self.all_tasks = tasks == "all"
        self.features = as_feature_map(features)
        self.needs: Needs | None = None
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

    def require(self, needs: Needs) -> None:
        """Declare what the policy reads (before ``setup``): inputs it needs must be in the dataset,
        inputs it does not need (a prompt, object poses, a camera) are not read."""
        if self.train_set is not None:
            raise RuntimeError("PushDataModule.require must come before setup()")
        self.needs = needs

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

    def plan(self, reader: LeRobotReader) -> ReadPlan:
        """How ``reader``'s dataset is read for this module (and its policy, see :meth:`require`)."""
        return plan_reading(reader, self.features, self.needs, image_hw=self.image_hw)

    def _load(self, root: Path, need_val: bool = True) -> _Source:
        """Validate ``root``, check it against the feature map and the policy's needs, put it on the
        control timeline, keep the requested skills, split by episode, cache its frames.
        ``need_val``: refuse a ``val_fraction`` that leaves this dataset no validation episode."""
        reader = LeRobotReader(root)
        reader.validate()
        plan = self.plan(reader)
        plan.raise_if_unfit()
        log.info("%s through the feature map (%s):\n%s", root, self.features.describe(), plan.report())
        for note in plan.notes:
            if "IGNORED" in note:
                log.warning("%s: %s", root, note)
        timeline, columns, prompts = self._read_columns(reader, plan)
        table = build_episode_table(
            root,
            timeline.starts,
            timeline.lengths,
            plan.skills,
            prompts,
            prompt_image_size(reader, plan.prompt, plan.cameras.get(keys.IMAGE_TABLE, keys.IMAGE_TABLE))
            if prompts is not None
            else None,
            self.image_hw,
            raw_tasks=reader.episode_tasks(),
        )
        chosen = select_episodes(
            table.tasks, self.tasks, keep_unmapped=self.all_tasks and table.goals is None
        )
        if len(chosen) == 0:
            raise ValueError(
                f"{root} has no episodes of tasks {list(self.tasks)}; it has {reader.task_counts()}"
                " (map free-text tasks to skills with data.features.tasks)"
            )
        train, val = split_episodes(chosen, table.tasks, self.val_fraction, self.seed, at_least_one=need_val)
        if need_val and self.val_fraction > 0 and len(val) == 0:
            raise ValueError(
                f"data.val_fraction={self.val_fraction} leaves no validation episode out of {len(chosen)} "
                f"in {root}: set data.val_fraction=0 to train without validation"
            )
        cache_dir = default_cache_dir(root, self.cache_root)
        frames = {
            cam: FrameCache.build_or_load(reader, src, *self.image_hw, cache_dir)
            for cam, src in plan.cameras.items()
        }
        if self.env_state_source is not None and keys.ENV_STATE in columns:
            columns[keys.ENV_STATE] = self._source_env_state(
                self.env_state_source, reader, timeline, frames, cache_dir
            )
        return _Source(root, columns, table, frames, train, val, timeline)

    def _source_env_state(
        self,
        source: Callable[[LeRobotReader, FrameCache, Path], np.ndarray],
        reader: LeRobotReader,
        timeline: Timeline,
        frames: Mapping[str, FrameCache],
        cache_dir: Path,
    ) -> np.ndarray:
        """``env_state_source``'s object poses on the control timeline (from the table frames)."""
        table = frames.get(keys.IMAGE_TABLE) or FrameCache.build_or_load(
            reader, self.features.cameras["table"], *self.image_hw, cache_dir
        )
        env_state = np.asarray(source(reader, table, cache_dir), dtype=np.float32)
        want = (reader.num_frames, keys.ENV_STATE_DIM)
        if env_state.shape != want:
            raise ValueError(
                f"env_state_source gave {env_state.shape} for {reader.root}, expected {want} "
                f"(one row of {keys.ENV_STATE!r} per frame)"
            )
        return env_state if timeline.identity else interpolate(env_state, timeline.obs_pos, "objects")

    @staticmethod
    def _read_columns(
        reader: LeRobotReader, plan: ReadPlan
    ) -> tuple[Timeline, dict[str, np.ndarray], np.ndarray | None]:
        """The control timeline, the low-dim columns on it (upp keys) and each episode's prompt."""
        wanted = [*plan.lowdim.values(), *([plan.prompt] if plan.prompt else [])]
        raw = reader.read_columns(list(dict.fromkeys(wanted)))
        starts = reader.episodes["dataset_from_index"].to_numpy().astype(np.int64)
        lengths = reader.episodes["length"].to_numpy().astype(np.int64)
        timeline = control_timeline(starts, lengths, reader.fps, plan.control_fps)
        if timeline.identity:
            columns = {upp: raw[src] for upp, src in plan.lowdim.items()}
        else:
            columns = {
                upp: interpolate(
                    raw[src],
                    timeline.action_pos if upp == keys.ACTION else timeline.obs_pos,
                    _INTERPOLATION[upp],
                )
                for upp, src in plan.lowdim.items()
            }
        prompts = raw[plan.prompt][starts] if plan.prompt else None
        return timeline, columns, prompts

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
