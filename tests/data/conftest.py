"""Synthetic pushing episodes and small datasets written with upp's writer."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from upp import keys
from upp.data.episode import Episode, push_features
from upp.data.reader import LeRobotReader
from upp.data.writer import LeRobotWriter
from upp.prompt import TASKS, Prompt

HW = (48, 64)  # small camera frames (H, W) for fast tests
FIXTURES = Path(__file__).parent / "fixtures"
LEROBOT_FIXTURE = FIXTURES / "lerobot_v3_tiny"


def frames_for(seed: int, n: int, hw: tuple[int, int] = HW) -> np.ndarray:
    """(n, H, W, 3) uint8 smooth images (they survive lossy coding well) that differ per frame:
    diagonal sinusoidal stripes (mostly brightness: chroma is subsampled by yuv420p) that drift
    3 px per frame, phase-shifted per seed."""
    h, w = hw
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    amplitude = np.array([80.0, 60.0, 40.0])  # per channel
    out = np.empty((n, h, w, 3), np.uint8)
    for i in range(n):
        wave = np.sin(2 * np.pi * (xx + 3 * i + 5 * seed) / 32 + yy / 10)  # (H, W)
        out[i] = np.round(128 + wave[..., None] * amplitude).astype(np.uint8)
    return out


def make_episode(seed: int, n: int, task: str | None = None, hw: tuple[int, int] = HW) -> Episode:
    """A pushing episode with values that identify it: state[t] = 100 * seed + t + j / 10."""
    task = task or TASKS[seed % len(TASKS)]
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=np.float32)[:, None]
    state = (100 * seed + t + np.arange(7) / 10).astype(np.float32)  # (n, 7)
    u1 = (float(rng.uniform(5, hw[1] - 5)), float(rng.uniform(5, hw[0] - 5)))
    u2 = (u1[0] + 7.0, u1[1] - 3.0)
    table = frames_for(seed, n, hw)
    return Episode.push(
        Prompt(task, u1, u2, (hw[1], hw[0])),
        table=table,
        wrist=table[:, ::-1].copy(),
        state=state,
        action=state + 0.5,
        env_state=rng.normal(size=(n, keys.ENV_STATE_DIM)).astype(np.float32),
        scene_seed=seed,
    )


def write_dataset(root: Path, episodes: list[Episode], **kwargs) -> Path:
    with LeRobotWriter(root, push_features(HW, HW), **kwargs) as writer:
        for ep in episodes:
            writer.add_episode(ep)
    return root


def default_episodes() -> list[Episode]:
    return [make_episode(s, n) for s, n in [(0, 12), (1, 7), (2, 9), (3, 5), (4, 11), (5, 6)]]


@pytest.fixture
def episodes() -> list[Episode]:
    return default_episodes()


@pytest.fixture(scope="session")
def _dataset_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("template") / "ds", default_episodes())


@pytest.fixture
def dataset(tmp_path: Path, _dataset_template: Path) -> Path:
    """A fresh copy (tests may damage it) of a dataset holding :func:`default_episodes`."""
    return Path(shutil.copytree(_dataset_template, tmp_path / "ds"))


def set_stored_value(
    root: Path, key: str, episode: int, frame: int, value: float, component: int = 0
) -> Path:
    """Overwrite ``key[component]`` (a fixed-size list column, as both writers store vectors; or a
    scalar column) of frame ``frame`` of episode ``episode`` in the data parquet that holds it (a
    damaged copy for tests); returns that file's path relative to ``root``."""
    for path in LeRobotReader(root).data_files():
        table = pq.read_table(path)
        hit = (table.column("episode_index").to_numpy() == episode) & (
            table.column("frame_index").to_numpy() == frame
        )
        if hit.any():
            break
    else:
        raise ValueError(f"{root} has no frame {frame} of episode {episode}")
    column = table.column(key).combine_chunks()
    is_list = pa.types.is_fixed_size_list(column.type)
    values = (column.flatten() if is_list else column).to_numpy(zero_copy_only=False)
    values = values.reshape(len(column), -1).copy()
    values[np.flatnonzero(hit)[0], component] = value
    flat = pa.array(values.ravel(), type=column.type.value_type if is_list else column.type)
    rows = pa.FixedSizeListArray.from_arrays(flat, type=column.type) if is_list else flat
    pq.write_table(table.set_column(table.column_names.index(key), key, rows), path)
    return path.relative_to(root)
