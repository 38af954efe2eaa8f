"""The LeRobot v3.0 dataset layout: file templates, default columns and limits.

These are the published facts of the format (huggingface/lerobot ``src/lerobot/datasets/utils.py``,
``CODEBASE_VERSION = "v3.0"``), kept in one place so the writer, the reader and the validator agree.
Paths are relative to the dataset root.
"""

from __future__ import annotations

from pathlib import Path

CODEBASE_VERSION = "v3.0"

INFO_PATH = "meta/info.json"
STATS_PATH = "meta/stats.json"
TASKS_PATH = "meta/tasks.parquet"
EPISODES_DIR = "meta/episodes"
DATA_DIR = "data"
VIDEO_DIR = "videos"

CHUNK_FILE_PATTERN = "chunk-{chunk_index:03d}/file-{file_index:03d}"
EPISODES_PATH = EPISODES_DIR + "/" + CHUNK_FILE_PATTERN + ".parquet"
DATA_PATH = DATA_DIR + "/" + CHUNK_FILE_PATTERN + ".parquet"
VIDEO_PATH = VIDEO_DIR + "/{video_key}/" + CHUNK_FILE_PATTERN + ".mp4"

DEFAULT_CHUNK_SIZE = 1000  # files per chunk folder
DEFAULT_DATA_FILE_SIZE_IN_MB = 100
DEFAULT_VIDEO_FILE_SIZE_IN_MB = 200

# Columns every dataset has besides its own features (each of shape [1]).
DEFAULT_FEATURES: dict[str, dict] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}

QUANTILES: dict[str, float] = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
STAT_NAMES: tuple[str, ...] = ("min", "max", "mean", "std", "count", *QUANTILES)

TIMESTAMP_TOLERANCE_S = 1e-4
"""Largest allowed gap between a frame's timestamp and ``frame_index / fps`` (LeRobot's default)."""

# upp's own per-episode columns in meta/episodes (extra columns are allowed by the format).
SCENE_SEED_COLUMN = "upp/scene_seed"
EPISODE_METADATA_PREFIX = "upp/"

# Where the writer keeps temporary files and its commit journal (hidden, outside every glob the
# format uses, removed when the writer closes).
STAGING_DIR = ".upp_staging"
JOURNAL_NAME = "journal.json"
LOCK_NAME = "writer.lock"


def episodes_path(chunk_index: int, file_index: int) -> str:
    return EPISODES_PATH.format(chunk_index=chunk_index, file_index=file_index)


def data_path(info: dict, chunk_index: int, file_index: int) -> str:
    return info.get("data_path", DATA_PATH).format(chunk_index=chunk_index, file_index=file_index)


def video_path(info: dict, video_key: str, chunk_index: int, file_index: int) -> str:
    template = info.get("video_path") or VIDEO_PATH
    return template.format(video_key=video_key, chunk_index=chunk_index, file_index=file_index)


def next_file(chunk_index: int, file_index: int, chunks_size: int) -> tuple[int, int]:
    """The (chunk, file) after ``(chunk_index, file_index)``: a chunk holds ``chunks_size`` files."""
    if file_index >= chunks_size - 1:
        return chunk_index + 1, 0
    return chunk_index, file_index + 1


def journal_path(root: Path) -> Path:
    return Path(root) / STAGING_DIR / JOURNAL_NAME


class InfoView:
    """Properties read from ``self.info`` (meta/info.json), shared by the reader and the writer."""

    info: dict

    @property
    def fps(self) -> int:
        return int(self.info["fps"])

    @property
    def features(self) -> dict[str, dict]:
        """All features, default columns included (info.json's ``features``)."""
        return self.info["features"]

    @property
    def video_keys(self) -> list[str]:
        return [k for k, ft in self.info["features"].items() if ft["dtype"] == "video"]
