"""Camera frames decoded once into a memory-mapped uint8 array at the training resolution.

Why: decoding AV1/H.264 per training sample costs more CPU than the model's data needs and leaves
the GPU waiting. The cache holds every frame of one camera as ``(N, 3, H, W)`` uint8 (row = the
dataset's global frame ``index``), so a batch is a fancy-indexed read from the page cache.

Files, in ``cache_dir``: ``<key>_<H>x<W>.u8`` (raw array) and ``<key>_<H>x<W>.json`` (header:
shape, dataset fingerprint). The header is written last and atomically; a cache whose header is
missing or whose fingerprint differs from the dataset's (any meta file, data or video file
changed) is rebuilt. A lock file serializes concurrent builds (e.g. a Hydra multirun).
Size: N * 3 * H * W bytes per camera (230 kB per frame at 320x240).
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from upp.data.reader import LeRobotReader

log = logging.getLogger(__name__)

_VERSION = 1


@dataclass
class FrameCache:
    """Read-only view of one camera's cached frames; pickles by path (safe for DataLoader workers)."""

    path: Path
    shape: tuple[int, int, int, int]  # (N, 3, H, W)

    def __post_init__(self) -> None:
        self._array: np.memmap | None = None

    @property
    def array(self) -> np.memmap:
        if self._array is None:  # opened lazily, once per process
            self._array = np.memmap(self.path, dtype=np.uint8, mode="r", shape=self.shape)
        return self._array

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, index: np.ndarray | int) -> np.ndarray:
        return self.array[index]

    def __getstate__(self) -> dict:
        return {"path": self.path, "shape": self.shape}

    def __setstate__(self, state: dict) -> None:
        self.path, self.shape, self._array = state["path"], tuple(state["shape"]), None

    @classmethod
    def build_or_load(
        cls, reader: LeRobotReader, key: str, height: int, width: int, cache_dir: str | Path
    ) -> FrameCache:
        """The cache of camera ``key`` of ``reader``'s dataset at ``height`` x ``width``, decoding
        the videos if no up-to-date cache exists."""
        if key not in reader.camera_keys:
            raise KeyError(f"{key!r} is not a camera of {reader.root}; have {reader.camera_keys}")
        if height <= 0 or width <= 0:
            raise ValueError(f"cache resolution must be positive, got {height}x{width}")
        cache_dir = Path(cache_dir)
        cache_dir.mkdir(parents=True, exist_ok=True)
        stem = f"{key}_{height}x{width}"
        data_path, header_path = cache_dir / f"{stem}.u8", cache_dir / f"{stem}.json"
        shape = (reader.num_frames, 3, height, width)
        fingerprint = reader.fingerprint()
        with open(cache_dir / f"{stem}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not _is_current(header_path, data_path, shape, fingerprint):
                _build(reader, key, height, width, data_path, header_path, shape, fingerprint)
        return cls(data_path, shape)


def _is_current(header_path: Path, data_path: Path, shape: tuple, fingerprint: str) -> bool:
    if not (header_path.is_file() and data_path.is_file()):
        return False
    try:
        header = json.loads(header_path.read_text())
    except json.JSONDecodeError:
        return False
    return (
        header.get("version") == _VERSION
        and header.get("fingerprint") == fingerprint
        and tuple(header.get("shape", ())) == shape
        and data_path.stat().st_size == int(np.prod(shape))
    )


def _build(
    reader: LeRobotReader,
    key: str,
    height: int,
    width: int,
    data_path: Path,
    header_path: Path,
    shape: tuple[int, int, int, int],
    fingerprint: str,
) -> None:
    header_path.unlink(missing_ok=True)
    tmp = data_path.with_name(data_path.name + ".tmp")
    gib = np.prod(shape) / 2**30
    log.info("decoding %s of %s into %s (%d frames, %.2f GiB)", key, reader.root, data_path, shape[0], gib)
    out = np.memmap(tmp, dtype=np.uint8, mode="w+", shape=shape)
    starts = reader.episodes["dataset_from_index"].to_numpy()
    n_eps = reader.num_episodes
    for e in range(n_eps):
        row = int(starts[e])
        for frame in reader.episode_frames(key, e, size_hw=(height, width)):
            out[row] = frame.transpose(2, 0, 1)  # (H, W, 3) -> (3, H, W)
            row += 1
        if (e + 1) % max(1, n_eps // 10) == 0 or e + 1 == n_eps:
            log.info("  %s: %d/%d episodes decoded", key, e + 1, n_eps)
    out.flush()
    del out
    os.replace(tmp, data_path)
    header = {"version": _VERSION, "key": key, "shape": list(shape), "fingerprint": fingerprint}
    header_tmp = header_path.with_name(header_path.name + ".tmp")
    header_tmp.write_text(json.dumps(header))
    os.replace(header_tmp, header_path)
