"""Read and validate LeRobot v3.0 datasets, whoever wrote them (upp's writer or LeRobot's own).

:class:`LeRobotReader` parses the metadata (info.json, tasks, every meta/episodes file, stats) and
checks its internal consistency when opened (cheap); :meth:`LeRobotReader.validate` additionally
opens every data parquet and mp4 and checks frame counts and timestamps against the metadata, and
the stored values against the declared shapes (finite, ``prod(shape)`` a row: ``upp.data.values``).
Every problem raises :class:`DatasetError` naming the file and what is wrong.

Frames of episode ``e`` of camera ``k`` are read from ``videos/{k}/...`` at the episode's
``videos/{k}/from_timestamp + timestamp``, as LeRobot does.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from upp.data import layout, stats
from upp.data.values import value_problems
from upp.data.video import VideoError, decode_video, probe_video

_REQUIRED_INFO = ("codebase_version", "fps", "features", "total_episodes", "total_frames", "data_path")
_EPISODE_COLUMNS = (
    "episode_index",
    "tasks",
    "length",
    "data/chunk_index",
    "data/file_index",
    "dataset_from_index",
    "dataset_to_index",
)


class DatasetError(ValueError):
    """A dataset file is missing, unreadable, or disagrees with the metadata."""

    def __init__(self, path: Path | str, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = Path(path), problem


def read_parquet(path: Path, columns: Sequence[str] | None = None) -> pa.Table:
    """``pq.read_table`` with missing and truncated files reported as :class:`DatasetError`."""
    if not path.is_file():
        raise DatasetError(path, "missing file")
    try:
        return pq.read_table(path, columns=list(columns) if columns is not None else None)
    except (pa.ArrowInvalid, pa.ArrowIOError, OSError) as e:
        raise DatasetError(path, f"truncated or corrupt parquet ({e})") from e


class LeRobotReader(layout.InfoView):
    """A LeRobot v3.0 dataset on disk (read-only)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise DatasetError(self.root, "no such dataset folder")
        journal = layout.journal_path(self.root)
        if journal.exists():
            raise DatasetError(
                journal,
                "an interrupted write left a commit half-applied; open the folder with "
                "upp.data.LeRobotWriter to finish it before reading",
            )
        self.info = self._load_info()
        self.tasks = self._load_tasks()
        self.episodes = self._load_episodes()
        self.stats = self._load_stats()
        self._check_episodes()

    # ------------------------------------------------------------------ metadata

    def _load_info(self) -> dict[str, Any]:
        path = self.root / layout.INFO_PATH
        if not path.is_file():
            raise DatasetError(path, "missing meta file (is this a LeRobot dataset?)")
        try:
            info = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise DatasetError(path, f"not valid JSON ({e})") from e
        missing = [k for k in _REQUIRED_INFO if k not in info]
        if missing:
            raise DatasetError(path, f"missing fields {missing}")
        version = str(info["codebase_version"])
        if not version.startswith("v3."):
            raise DatasetError(
                path,
                f"codebase_version {version!r} is not v3.x; convert older datasets with LeRobot's "
                "v2.1 -> v3.0 converter",
            )
        for key, ft in info["features"].items():
            if not {"dtype", "shape"} <= set(ft):
                raise DatasetError(path, f"feature {key!r} needs 'dtype' and 'shape', got {sorted(ft)}")
        if any(ft["dtype"] == "video" for ft in info["features"].values()) and not info.get("video_path"):
            raise DatasetError(path, "has video features but no video_path")
        return info

    def _load_tasks(self) -> dict[str, int]:
        path = self.root / layout.TASKS_PATH
        table = read_parquet(path)
        frame = table.to_pandas()
        if "task_index" not in frame.columns:
            raise DatasetError(path, f"needs a task_index column, got {list(frame.columns)}")
        if "task" in frame.columns:  # written without a pandas index
            frame = frame.set_index("task")
        return {str(t): int(i) for t, i in zip(frame.index, frame["task_index"], strict=True)}

    def _load_episodes(self) -> pd.DataFrame:
        folder = self.root / layout.EPISODES_DIR
        files = sorted(folder.glob("*/*.parquet"))
        if not files:
            raise DatasetError(folder, "missing meta files (no episodes parquet)")
        parts = []
        for path in files:
            if not path.is_file():
                raise DatasetError(path, "missing file")
            try:
                names = pq.read_schema(path).names
            except (pa.ArrowInvalid, OSError) as e:
                raise DatasetError(path, f"truncated or corrupt parquet ({e})") from e
            table = read_parquet(path, [n for n in names if not n.startswith("stats/")])
            missing = [c for c in _EPISODE_COLUMNS if c not in table.column_names]
            missing += [
                f"videos/{k}/{c}"
                for k in self.video_keys
                for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
                if f"videos/{k}/{c}" not in table.column_names
            ]
            if missing:
                raise DatasetError(path, f"missing episode columns {missing}")
            parts.append(table.to_pandas())
        episodes = pd.concat(parts, ignore_index=True).sort_values("episode_index", kind="stable")
        return episodes.reset_index(drop=True)

    def _load_stats(self) -> dict[str, stats.Stats] | None:
        path = self.root / layout.STATS_PATH
        if not path.is_file():
            return None
        try:
            return stats.from_json(json.loads(path.read_text()))
        except json.JSONDecodeError as e:
            raise DatasetError(path, f"not valid JSON ({e})") from e

    def _check_episodes(self) -> None:
        info_path = self.root / layout.INFO_PATH
        eps = self.episodes
        n = len(eps)
        if n != self.info["total_episodes"]:
            raise DatasetError(
                info_path, f"total_episodes is {self.info['total_episodes']} but meta/episodes lists {n}"
            )
        if n == 0:
            raise DatasetError(info_path, "dataset has no episodes")
        idx = eps["episode_index"].to_numpy()
        if not np.array_equal(idx, np.arange(n)):
            raise DatasetError(self.root / layout.EPISODES_DIR, f"episode_index is not 0..{n - 1}")
        lengths = eps["length"].to_numpy()
        if (lengths <= 0).any():
            raise DatasetError(self.root / layout.EPISODES_DIR, "an episode has no frames")
        starts, ends = eps["dataset_from_index"].to_numpy(), eps["dataset_to_index"].to_numpy()
        if not (
            np.array_equal(ends - starts, lengths)
            and starts[0] == 0
            and np.array_equal(starts[1:], ends[:-1])
        ):
            raise DatasetError(
                self.root / layout.EPISODES_DIR,
                "dataset_from_index/dataset_to_index do not tile the frames by episode length",
            )
        if int(lengths.sum()) != self.info["total_frames"]:
            raise DatasetError(
                info_path,
                f"total_frames is {self.info['total_frames']} but episode lengths sum to {int(lengths.sum())}",
            )
        unknown = sorted({str(t) for ts in eps["tasks"] for t in ts} - set(self.tasks))
        if unknown:
            raise DatasetError(self.root / layout.TASKS_PATH, f"episodes use tasks missing here: {unknown}")
        fps = self.fps
        for key in self.video_keys:
            span = (
                eps[f"videos/{key}/to_timestamp"].to_numpy() - eps[f"videos/{key}/from_timestamp"].to_numpy()
            )
            bad = np.flatnonzero(np.abs(span * fps - lengths) > 0.5)
            if len(bad):
                e = int(bad[0])
                raise DatasetError(
                    self.root / layout.EPISODES_DIR,
                    f"episode {e}: {key} spans {span[e]:.4f} s = {span[e] * fps:.2f} frames but has "
                    f"length {lengths[e]} (mismatched frame counts)",
                )

    # ------------------------------------------------------------------ properties

    @property
    def num_episodes(self) -> int:
        return len(self.episodes)

    @property
    def num_frames(self) -> int:
        return int(self.info["total_frames"])

    def episode_tasks(self) -> list[str]:
        """The (first) task string of every episode, in episode order."""
        return [str(ts[0]) for ts in self.episodes["tasks"]]

    def task_counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for t in self.episode_tasks():
            out[t] = out.get(t, 0) + 1
        return out

    def data_files(self) -> list[Path]:
        pairs = self.episodes[["data/chunk_index", "data/file_index"]].drop_duplicates()
        return [
            self.root / layout.data_path(self.info, int(c), int(f)) for c, f in pairs.itertuples(index=False)
        ]

    def video_file(self, key: str, episode_index: int) -> Path:
        ep = self.episodes.iloc[episode_index]
        chunk, file = int(ep[f"videos/{key}/chunk_index"]), int(ep[f"videos/{key}/file_index"])
        return self.root / layout.video_path(self.info, key, chunk, file)

    def fingerprint(self) -> str:
        """Changes whenever the dataset's content changes (meta bytes, file sizes and mtimes)."""
        import hashlib

        h = hashlib.sha1()
        for path in sorted(self.root.glob("meta/**/*")):
            if path.is_file():
                h.update(path.relative_to(self.root).as_posix().encode())
                h.update(path.read_bytes())
        for path in sorted([*self.root.glob("data/*/*.parquet"), *self.root.glob("videos/*/*/*.mp4")]):
            st = path.stat()
            h.update(f"{path.relative_to(self.root).as_posix()}:{st.st_size}:{st.st_mtime_ns}".encode())
        return h.hexdigest()

    # ------------------------------------------------------------------ data

    def read_columns(self, keys: Sequence[str]) -> dict[str, np.ndarray]:
        """All frames of the non-video features ``keys``, in global ``index`` order: scalar features
        as (N,), vectors as (N, D)."""
        for key in keys:
            if key not in self.features or self.features[key]["dtype"] in ("video", "image"):
                raise KeyError(
                    f"{key!r} is not a non-video feature of {self.root}; have {sorted(self.features)}"
                )
        parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        order = []
        for path in self.data_files():
            table = read_parquet(path, [*keys, "index"] if "index" not in keys else list(keys))
            order.append(table.column("index").to_numpy())
            for key in keys:
                parts[key].append(_column_to_numpy(table.column(key), path, key))
        index = np.concatenate(order)
        perm = np.argsort(index, kind="stable")
        return {k: np.concatenate(v)[perm] for k, v in parts.items()}

    @property
    def image_keys(self) -> list[str]:
        """Cameras stored as images inside the data parquet (dtype ``image``: LeRobot's
        ``use_videos=False``, an encoded PNG/JPEG ``{bytes, path}`` struct per frame)."""
        return [k for k, ft in self.features.items() if ft["dtype"] == "image"]

    @property
    def camera_keys(self) -> list[str]:
        """Every camera: video features, then image features."""
        return [*self.video_keys, *self.image_keys]

    def episode_frames(
        self, key: str, episode_index: int, size_hw: tuple[int, int] | None = None
    ) -> Iterator[np.ndarray]:
        """Decode the frames (H, W, 3) uint8 of one episode of camera ``key``, in order."""
        if key in self.image_keys:
            yield from self._parquet_frames(key, episode_index, size_hw)
            return
        if key not in self.video_keys:
            raise KeyError(f"{key!r} is not a camera of {self.root}; have {self.camera_keys}")
        ep = self.episodes.iloc[episode_index]
        path = self.video_file(key, episode_index)
        try:
            yield from decode_video(
                path, float(ep[f"videos/{key}/from_timestamp"]), int(ep["length"]), self.fps, size_hw=size_hw
            )
        except VideoError as e:
            raise DatasetError(path, f"episode {episode_index}: {e}") from e

    def _parquet_frames(
        self, key: str, episode_index: int, size_hw: tuple[int, int] | None
    ) -> Iterator[np.ndarray]:
        ep = self.episodes.iloc[episode_index]
        path = self.root / layout.data_path(
            self.info, int(ep["data/chunk_index"]), int(ep["data/file_index"])
        )
        table = read_parquet(path, [key, "episode_index", "frame_index"])
        rows = np.flatnonzero(table.column("episode_index").to_numpy() == episode_index)
        rows = rows[np.argsort(table.column("frame_index").to_numpy()[rows], kind="stable")]
        cells = table.column(key).combine_chunks()
        h, w = (int(v) for v in self.features[key]["shape"][:2])
        for i, row in enumerate(rows):
            cell = cells[int(row)].as_py()
            data = cell.get("bytes") if isinstance(cell, dict) else None
            image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR) if data else None
            if image is None:
                raise DatasetError(
                    path, f"episode {episode_index} frame {i}: {key} holds no decodable image bytes"
                )
            if image.shape[:2] != (h, w):
                raise DatasetError(
                    path,
                    f"episode {episode_index} frame {i}: {key} is {image.shape[0]}x{image.shape[1]}, "
                    f"features say {h}x{w}",
                )
            rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
            if size_hw is not None and tuple(size_hw) != (h, w):
                rgb = cv2.resize(rgb, (size_hw[1], size_hw[0]), interpolation=cv2.INTER_AREA)
            yield rgb

    # ------------------------------------------------------------------ validation

    def validate(self, decode: bool = False) -> None:
        """Open every data file and video and check them against the metadata (frame counts,
        timestamps, row widths, finite values); with ``decode`` also decode every frame. Raises
        :class:`DatasetError` on the first file with a problem."""
        if self.stats is None:
            raise DatasetError(self.root / layout.STATS_PATH, "missing meta file")
        self._validate_data()
        for key in self.video_keys:
            self._validate_videos(key, decode)
        if decode:
            for key in self.image_keys:
                for e in range(self.num_episodes):
                    for _ in self.episode_frames(key, e):
                        pass

    def _validate_data(self) -> None:
        eps = self.episodes
        fps = self.fps
        own = [k for k, ft in self.features.items() if ft["dtype"] != "video"]
        for (chunk, file), group in eps.groupby(["data/chunk_index", "data/file_index"], sort=True):
            path = self.root / layout.data_path(self.info, int(chunk), int(file))
            table = read_parquet(path)
            missing = [k for k in own if k not in table.column_names]
            if missing:
                raise DatasetError(path, f"missing columns {missing}")
            want = int(group["length"].sum())
            ep_col = table.column("episode_index").to_numpy()
            listed = set(group["episode_index"].tolist())
            present = set(np.unique(ep_col).tolist())
            if present != listed:
                raise DatasetError(
                    path,
                    f"holds episodes {sorted(present)[:10]} but meta/episodes places {sorted(listed)[:10]} here",
                )
            if table.num_rows != want:
                raise DatasetError(
                    path,
                    f"has {table.num_rows} rows but its episodes have {want} frames (mismatched frame counts)",
                )
            frame_index = table.column("frame_index").to_numpy()
            index = table.column("index").to_numpy()
            ts = table.column("timestamp").to_numpy().astype(np.float64)
            for _, ep in group.iterrows():
                e = int(ep["episode_index"])
                rows = np.flatnonzero(ep_col == e)
                n = int(ep["length"])
                fi = frame_index[rows]
                if len(rows) != n or not np.array_equal(np.sort(fi), np.arange(n)):
                    raise DatasetError(
                        path, f"episode {e}: frame_index is not 0..{n - 1} (mismatched frame counts)"
                    )
                order = rows[np.argsort(fi)]
                if not np.array_equal(index[order], int(ep["dataset_from_index"]) + np.arange(n)):
                    raise DatasetError(path, f"episode {e}: index does not run from dataset_from_index")
                err = np.abs(ts[order] - np.arange(n) / fps)
                if err.max() > layout.TIMESTAMP_TOLERANCE_S:
                    k = int(np.argmax(err))
                    raise DatasetError(
                        path,
                        f"episode {e}: bad timestamps: frame {k} at {ts[order][k]:.6f} s, expected "
                        f"{k / fps:.6f} s (frame_index / fps)",
                    )
            problem = value_problems(table, self.features)
            if problem is not None:
                raise DatasetError(path, problem)

    def _validate_videos(self, key: str, decode: bool) -> None:
        eps = self.episodes
        fps = self.fps
        h, w = self.features[key]["shape"][:2]
        cols = [f"videos/{key}/chunk_index", f"videos/{key}/file_index"]
        for (chunk, file), group in eps.groupby(cols, sort=True):
            path = self.root / layout.video_path(self.info, key, int(chunk), int(file))
            if not path.is_file():
                raise DatasetError(
                    path, f"missing video file (episodes {group['episode_index'].tolist()[:5]})"
                )
            try:
                probe = probe_video(path)
            except VideoError as e:
                raise DatasetError(path, str(e).removeprefix(f"{path}: ")) from e
            if (probe.height, probe.width) != (h, w):
                raise DatasetError(path, f"frames are {probe.height}x{probe.width}, features say {h}x{w}")
            times = probe.frame_times_s
            for _, ep in group.iterrows():
                e, n = int(ep["episode_index"]), int(ep["length"])
                start = float(ep[f"videos/{key}/from_timestamp"])
                want = start + np.arange(n) / fps
                bad = np.flatnonzero(_nearest_gap_s(times, want) > layout.TIMESTAMP_TOLERANCE_S)
                if len(bad):
                    last_s = times[-1] if len(times) else -np.inf
                    why = "truncated?" if want[bad[0]] > last_s else "mismatched timestamps"
                    raise DatasetError(
                        path,
                        f"episode {e}: no frame at {want[bad[0]]:.4f} s (frame {int(bad[0])} of {n}); the file "
                        f"holds {len(times)} frames up to {max(last_s, 0.0):.4f} s ({why})",
                    )
                if decode:
                    for _ in self.episode_frames(key, e):
                        pass


def _nearest_gap_s(times: np.ndarray, want: np.ndarray) -> np.ndarray:
    """Distance from each wanted time to the nearest of the sorted ``times`` (inf if none)."""
    if len(times) == 0:
        return np.full(len(want), np.inf)
    pos = np.searchsorted(times, want)
    below = times[np.clip(pos - 1, 0, len(times) - 1)]
    above = times[np.clip(pos, 0, len(times) - 1)]
    return np.minimum(np.abs(want - below), np.abs(above - want))


def _column_to_numpy(column: pa.ChunkedArray, path: Path, key: str) -> np.ndarray:
    """A parquet column as numpy: (N,) for scalars, (N, D) for fixed or variable-size lists."""
    col = column.combine_chunks()
    if (
        pa.types.is_fixed_size_list(col.type)
        or pa.types.is_list(col.type)
        or pa.types.is_large_list(col.type)
    ):
        flat = col.flatten().to_numpy(zero_copy_only=False)
        n = len(col)
        if n == 0:
            return flat.reshape(0, 0)
        if len(flat) % n:
            raise DatasetError(path, f"column {key!r} has rows of different lengths")
        return flat.reshape(n, len(flat) // n)
    return col.to_numpy(zero_copy_only=False)
