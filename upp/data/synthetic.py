"""A synthetic pushing-shaped dataset, for smoke tests and for trying configs without a simulator.

Every sample has the exact keys and shapes of a real training batch (see ``upp.keys``), and the
actions depend on the inputs (so a model can learn something): the action chunk moves the
end-effector from its current position towards the point the goal vector's ``u1`` names, in a
straight line at constant speed, and the table image shows a bright square at ``u1``.
"""

from __future__ import annotations

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from upp import keys
from upp.data.checks import check_data_args
from upp.data.sampler import EpochShuffleSampler, ResumableDataLoader, loader_generator
from upp.normalize import relative_to_state, summary_stats
from upp.prompt import TASKS, Prompt, task_index

_WORKSPACE_X_M = (0.15, 0.45)
_WORKSPACE_Y_M = (-0.30, 0.30)
_EE_HEIGHT_M = 0.008


def _planar_pose(xy: np.ndarray, yaw_rad: float) -> np.ndarray:
    """7-D pose [x, y, z, qw, qx, qy, qz] with yaw about +z."""
    return np.array(
        [xy[0], xy[1], _EE_HEIGHT_M, np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)], dtype=np.float32
    )


def resolve_tasks(tasks: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """``"all"``, one task name, or a list of names -> a tuple of task names (validated)."""
    names = TASKS if tasks == "all" else (tasks,) if isinstance(tasks, str) else tuple(tasks)
    for name in names:
        task_index(name)
    if not names:
        raise ValueError("tasks must name at least one of " + str(list(TASKS)))
    return tuple(names)


class SyntheticPushDataset(Dataset):
    """``size`` deterministic samples (sample i is drawn from ``seed + i``)."""

    def __init__(
        self,
        size: int,
        n_obs_steps: int,
        horizon: int,
        image_height: int,
        image_width: int,
        seed: int = 0,
        tasks: tuple[str, ...] = TASKS,
    ) -> None:
        if size <= 0:
            raise ValueError(f"size must be positive, got {size}")
        if min(n_obs_steps, horizon, image_height, image_width) <= 0:
            raise ValueError(
                "n_obs_steps, horizon, image_height, image_width must be positive, got "
                f"{(n_obs_steps, horizon, image_height, image_width)}"
            )
        self.size, self.seed, self.tasks = size, seed, tuple(tasks)
        self.n_obs_steps, self.horizon = n_obs_steps, horizon
        self.height, self.width = image_height, image_width

    def __len__(self) -> int:
        return self.size

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng(self.seed + i)
        t_obs, h, w = self.n_obs_steps, self.height, self.width
        task = TASKS.index(self.tasks[int(rng.integers(len(self.tasks)))])
        u1 = (float(rng.uniform(0.1, 0.9) * w), float(rng.uniform(0.1, 0.9) * h))
        u2 = (float(rng.uniform(0.1, 0.9) * w), float(rng.uniform(0.1, 0.9) * h))
        prompt = Prompt(TASKS[task], u1, u2, (w, h))
        target_xy = np.array(
            [
                _WORKSPACE_X_M[0] + (u1[1] / h) * (_WORKSPACE_X_M[1] - _WORKSPACE_X_M[0]),
                _WORKSPACE_Y_M[0] + (u1[0] / w) * (_WORKSPACE_Y_M[1] - _WORKSPACE_Y_M[0]),
            ]
        )
        start_xy = rng.uniform([_WORKSPACE_X_M[0], _WORKSPACE_Y_M[0]], [_WORKSPACE_X_M[1], _WORKSPACE_Y_M[1]])
        yaw = float(rng.uniform(-np.pi / 2, np.pi / 2))
        step_xy = np.clip(target_xy - start_xy, -0.01, 0.01)  # 1 cm per 10 Hz tick at most
        past = [_planar_pose(start_xy - (t_obs - 1 - k) * step_xy, yaw) for k in range(t_obs)]
        future = [_planar_pose(start_xy + (k + 1) * step_xy, yaw) for k in range(self.horizon)]
        table = rng.integers(0, 40, size=(t_obs, 3, h, w), dtype=np.uint8)
        r = max(1, min(h, w) // 16)
        cy, cx = int(u1[1]), int(u1[0])
        table[:, :, max(0, cy - r) : cy + r, max(0, cx - r) : cx + r] = 255
        wrist = rng.integers(0, 255, size=(t_obs, 3, h, w), dtype=np.uint8)
        env_state = np.zeros((t_obs, keys.ENV_STATE_DIM), dtype=np.float32)
        env_state[:, :4] = (*target_xy, yaw, 1.0)
        return {
            keys.IMAGE_TABLE: torch.from_numpy(table),  # (T_obs, 3, H, W)
            keys.IMAGE_WRIST: torch.from_numpy(wrist),  # (T_obs, 3, H, W)
            keys.STATE: torch.from_numpy(np.stack(past)),  # (T_obs, 7)
            keys.ENV_STATE: torch.from_numpy(env_state),  # (T_obs, 24)
            keys.GOAL: torch.from_numpy(prompt.goal_vector()),  # (8,)
            keys.GOAL_IMAGE: torch.from_numpy(table[-1].copy()),  # (3, H, W)
            keys.ACTION: torch.from_numpy(np.stack(future)),  # (T_pred, 7)
            keys.ACTION_IS_PAD: torch.zeros(self.horizon, dtype=torch.bool),
            keys.TASK_INDEX: torch.tensor(task, dtype=torch.int64),
        }


def dataset_stats(dataset: Dataset, n: int = 256) -> dict[str, dict[str, torch.Tensor]]:
    """min/max/mean/std over the first ``n`` samples for the low-dimensional keys, and the
    chunk-relative actions (``keys.ACTION_RELATIVE``)."""
    samples = [dataset[i] for i in range(min(n, len(dataset)))]
    stats = {
        key: summary_stats(torch.cat([s[key].reshape(-1, s[key].shape[-1]) for s in samples]))
        for key in (keys.STATE, keys.ACTION, keys.ENV_STATE)
    }
    rel = [relative_to_state(s[keys.ACTION], s[keys.STATE][-1]) for s in samples]  # (T_pred, 7) each
    stats[keys.ACTION_RELATIVE] = summary_stats(torch.cat(rel))
    return stats


class SyntheticDataModule(L.LightningDataModule):
    """Train/val splits of :class:`SyntheticPushDataset` with disjoint seeds."""

    def __init__(
        self,
        n_obs_steps: int,
        horizon: int,
        image_height: int,
        image_width: int,
        train_size: int = 64,
        val_size: int = 16,
        batch_size: int = 8,
        num_workers: int = 0,
        seed: int = 0,
        tasks: str | list[str] = "all",
    ) -> None:
        super().__init__()
        check_data_args(
            n_obs_steps=n_obs_steps,
            horizon=horizon,
            image_height=image_height,
            image_width=image_width,
            train_size=train_size,
            val_size=val_size,
            batch_size=batch_size,
            num_workers=num_workers,
            seed=seed,
        )
        shape = dict(
            n_obs_steps=n_obs_steps,
            horizon=horizon,
            image_height=image_height,
            image_width=image_width,
            tasks=resolve_tasks(tasks),
        )
        self.train_set = SyntheticPushDataset(train_size, seed=seed, **shape)
        self.val_set = SyntheticPushDataset(val_size, seed=seed + 1_000_000, **shape)
        self.batch_size, self.num_workers, self.seed = batch_size, num_workers, seed
        self._stats: dict[str, dict[str, torch.Tensor]] | None = None

    @property
    def stats(self) -> dict[str, dict[str, torch.Tensor]]:
        """Normalization statistics of the training split."""
        if self._stats is None:
            self._stats = dataset_stats(self.train_set)
        return self._stats

    def train_dataloader(self) -> DataLoader:
        sampler = EpochShuffleSampler(len(self.train_set), seed=self.seed)
        return ResumableDataLoader(
            self.train_set,
            self.batch_size,
            sampler=sampler,
            num_workers=self.num_workers,
            drop_last=True,
            generator=loader_generator(self.seed),
        )

    def val_dataloader(self) -> DataLoader:
        return DataLoader(
            self.val_set,
            self.batch_size,
            num_workers=self.num_workers,
            generator=loader_generator(self.seed + 1),
        )
