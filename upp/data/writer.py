"""Write LeRobot v3.0 datasets: episode by episode, atomically, resumable.

One writer per dataset (a lock file enforces it). With several collection workers, the workers
produce :class:`~upp.data.episode.Episode` objects (numpy arrays) and send them to the one process
that owns the writer, which encodes and commits them; nothing else in the dataset folder needs
coordination::

    with LeRobotWriter(root, push_features()) as writer, ProcessPoolExecutor(4) as pool:
        todo = [s for s in seeds if s not in writer.recorded_seeds(task)]   # resume
        for episode in pool.map(run_expert, todo):                          # -> Episode | None
            if episode is not None:
                writer.add_episode(episode)

Each :meth:`LeRobotWriter.add_episode` is one atomic commit (``upp.data.atomic``):

- the episode's frames are appended to the current ``data/chunk-XXX/file-XXX.parquet`` (a new file
  once ``data_files_size_in_mb`` would be exceeded), its camera frames encoded and appended to each
  camera's current mp4 (losslessly, timestamps continuing at ``frame_index / fps``), and the
  episodes table, tasks, stats and ``meta/info.json`` rewritten;
- all new files are staged under ``.upp_staging/`` and fsynced, then renamed in place, meta last.

An interruption loses at most the episode being committed; reopening the folder with a writer
finishes or discards it (``upp.data.atomic.recover``) and continues after the last episode.
:meth:`LeRobotWriter.recorded_seeds` tells a collector which scenes are already in the dataset, and
adding an episode whose (task, scene_seed) is already recorded is refused.

Cost: appending rewrites the current data file and camera files (a stream copy, no re-encoding),
so a commit costs O(size of the current files), bounded by the file-size limits.
"""

from __future__ import annotations

import contextlib
import copy
import fcntl
import json
import os
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from upp import keys
from upp.data import layout, stats
from upp.data.atomic import Transaction, recover
from upp.data.episode import Episode, MetadataValue, validate_episode
from upp.data.episodes_table import EpisodesTable
from upp.data.video import VideoOptions, concat_videos, encode_video, frame_count, probe_video

_CODEC_NAMES = {"libsvtav1": "av1", "h264": "h264"}  # encoder -> codec name stored in info.json


def _strip_video_info(features: Mapping[str, dict]) -> dict[str, dict]:
    out = copy.deepcopy(dict(features))
    for ft in out.values():
        if ft.get("dtype") == "video":
            ft.pop("info", None)
        ft["shape"] = list(ft["shape"])
    return out


def _arrow_column(x: np.ndarray, ft: dict) -> pa.Array:
    """A data-parquet column: scalars for shape [1], fixed-size lists for vectors."""
    dtype = pa.from_numpy_dtype(np.dtype(ft["dtype"]))
    shape = list(ft["shape"])
    flat = pa.array(np.ascontiguousarray(x).reshape(-1).astype(ft["dtype"], copy=False), type=dtype)
    if shape == [1]:
        return flat
    if len(shape) != 1:
        raise ValueError(f"only scalar and vector features are supported in parquet, got shape {shape}")
    return pa.FixedSizeListArray.from_arrays(flat, shape[0])


def _write_json(obj: Any, path: Path) -> None:
    """JSON as LeRobot writes it (indent 4); atomicity comes from the transaction."""
    with open(path, "w") as f:
        json.dump(obj, f, indent=4, ensure_ascii=False)


class LeRobotWriter(layout.InfoView):
    """Create or resume a LeRobot v3.0 dataset at ``root``.

    Args:
        root: dataset folder. A new one is created when it has no ``meta/info.json``.
        features: feature spec without the default columns (e.g. :func:`upp.data.episode.push_features`).
            Required for a new dataset; when resuming, it must match the dataset's (or be None).
        fps: recording rate (frames per second); must match when resuming.
        robot_type: stored in info.json.
        video: encoder settings (``VideoOptions``); the codec must match the files when resuming.
        chunks_size, data_files_size_in_mb, video_files_size_in_mb: LeRobot's file limits.
    """

    def __init__(
        self,
        root: str | Path,
        features: Mapping[str, dict] | None = None,
        *,
        fps: int = keys.FPS,
        robot_type: str | None = None,
        video: VideoOptions | None = None,
        chunks_size: int = layout.DEFAULT_CHUNK_SIZE,
        data_files_size_in_mb: float = layout.DEFAULT_DATA_FILE_SIZE_IN_MB,
        video_files_size_in_mb: float = layout.DEFAULT_VIDEO_FILE_SIZE_IN_MB,
    ) -> None:
        if int(fps) != fps or fps <= 0:
            raise ValueError(f"fps must be a positive integer, got {fps!r}")
        self.root = Path(root)
        self.video = video or VideoOptions()
        self._lock_fd: int | None = None
        self._buffer: dict[str, list[np.ndarray]] = {}
        self._broken = False
        self.root.mkdir(parents=True, exist_ok=True)
        self._acquire_lock()
        try:
            self.recovered_commit = recover(self.root)  # True: an interrupted commit was finished
            if (self.root / layout.INFO_PATH).exists():
                self._resume(features, int(fps))
            else:
                self._create(
                    features, int(fps), robot_type, chunks_size, data_files_size_in_mb, video_files_size_in_mb
                )
        except BaseException:
            self._release_lock()
            raise

    # ------------------------------------------------------------------ opening

    def _acquire_lock(self) -> None:
        staging = self.root / layout.STAGING_DIR
        path = staging / layout.LOCK_NAME
        while True:
            staging.mkdir(exist_ok=True)
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise RuntimeError(
                    f"{self.root} is open in another writer; use one writer process per dataset"
                ) from None
            try:  # the previous holder may have removed the file between our open and flock
                same = os.stat(path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                self._lock_fd = fd
                return
            os.close(fd)

    def _release_lock(self) -> None:
        """Remove the lock file (while still holding it), unlock, and drop the staging folder
        if nothing else is left in it."""
        if self._lock_fd is None:
            return
        staging = self.root / layout.STAGING_DIR
        with contextlib.suppress(FileNotFoundError):
            (staging / layout.LOCK_NAME).unlink()
        fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
        os.close(self._lock_fd)
        self._lock_fd = None
        with contextlib.suppress(OSError):
            staging.rmdir()

    def _create(
        self,
        features: Mapping[str, dict] | None,
        fps: int,
        robot_type: str | None,
        chunks_size: int,
        data_mb: float,
        video_mb: float,
    ) -> None:
        if features is None:
            raise ValueError(f"{self.root} has no {layout.INFO_PATH}: a new dataset needs `features`")
        clash = sorted(set(features) & set(layout.DEFAULT_FEATURES))
        if clash:
            raise ValueError(f"features must not redefine the default columns {clash}")
        stray = [p.name for p in self.root.iterdir() if p.name != layout.STAGING_DIR]
        if stray:
            raise FileExistsError(
                f"{self.root} is not empty ({sorted(stray)[:5]}) but has no {layout.INFO_PATH}; "
                "refusing to write a dataset into it"
            )
        for key, ft in features.items():
            if ft["dtype"] == "video":
                h, w, c = ft["shape"]
                if c != 3 or h % 2 or w % 2:
                    raise ValueError(
                        f"{key}: video features need shape [H, W, 3] with even H, W, got {ft['shape']}"
                    )
        has_video = any(ft["dtype"] == "video" for ft in features.values())
        self.info: dict[str, Any] = {
            "codebase_version": layout.CODEBASE_VERSION,
            "robot_type": robot_type,
            "total_episodes": 0,
            "total_frames": 0,
            "total_tasks": 0,
            "chunks_size": int(chunks_size),
            "data_files_size_in_mb": data_mb,
            "video_files_size_in_mb": video_mb,
            "fps": fps,
            "splits": {},
            "data_path": layout.DATA_PATH,
            "video_path": layout.VIDEO_PATH if has_video else None,
            "features": {**_strip_video_info(features), **copy.deepcopy(layout.DEFAULT_FEATURES)},
        }
        self.tasks: dict[str, int] = {}
        self._stats: dict[str, stats.Stats] | None = None
        self._seeds: set[tuple[str, int]] = set()
        self._episodes = EpisodesTable()
        self._data_file = (0, 0)
        self._data_table: pa.Table | None = None
        self._video_files: dict[str, tuple[int, int]] = {k: (0, 0) for k in self.video_keys}
        self._video_end_s: dict[str, float] = {k: 0.0 for k in self.video_keys}

    def _resume(self, features: Mapping[str, dict] | None, fps: int) -> None:
        from upp.data.reader import LeRobotReader  # the reader validates what we append to

        reader = LeRobotReader(self.root)
        reader.validate()  # never append to a dataset whose files disagree with its metadata
        self.info = copy.deepcopy(reader.info)
        if self.info["fps"] != fps:
            raise ValueError(f"{self.root} was recorded at {self.info['fps']} fps, not {fps}")
        own = {k: v for k, v in self.info["features"].items() if k not in layout.DEFAULT_FEATURES}
        if features is not None and _strip_video_info(own) != _strip_video_info(features):
            raise ValueError(
                f"features differ from those of {self.root}:\n  dataset: {_strip_video_info(own)}\n"
                f"  given:   {_strip_video_info(features)}"
            )
        for key in self.video_keys:
            codec = self.info["features"][key].get("info", {}).get("video.codec")
            if codec is not None and codec != _CODEC_NAMES[self.video.codec]:
                raise ValueError(f"{key} is encoded as {codec}; cannot append {self.video.codec} to it")
        self.tasks = dict(reader.tasks)
        self._stats = reader.stats
        eps = reader.episodes
        self._seeds = {
            (str(t[0]), int(s))
            for t, s in zip(eps["tasks"], eps.get(layout.SCENE_SEED_COLUMN, [None] * len(eps)), strict=True)
            if s is not None and not pd.isna(s)
        }
        last = eps.iloc[-1]
        self._episodes = EpisodesTable.load(self.root)
        self._data_file = (int(last["data/chunk_index"]), int(last["data/file_index"]))
        self._data_table = pq.read_table(self.root / layout.data_path(self.info, *self._data_file))
        self._video_files = {
            k: (int(last[f"videos/{k}/chunk_index"]), int(last[f"videos/{k}/file_index"]))
            for k in self.video_keys
        }
        self._video_end_s = {k: float(last[f"videos/{k}/to_timestamp"]) for k in self.video_keys}

    # ------------------------------------------------------------------ properties

    @property
    def num_episodes(self) -> int:
        return int(self.info["total_episodes"])

    @property
    def num_frames(self) -> int:
        return int(self.info["total_frames"])

    def recorded_seeds(self, task: str | None = None) -> frozenset[int]:
        """Scene seeds already in the dataset (of ``task``, or of any task)."""
        return frozenset(s for t, s in self._seeds if task is None or t == task)

    # ------------------------------------------------------------------ frame-by-frame API

    def add_frame(self, frame: Mapping[str, np.ndarray]) -> None:
        """Buffer one frame (feature key -> array of the feature's shape); see :meth:`save_episode`."""
        own = [k for k in self.info["features"] if k not in layout.DEFAULT_FEATURES]
        if set(frame) != set(own):
            raise ValueError(f"frame keys {sorted(frame)} do not match the dataset features {sorted(own)}")
        for k in own:
            self._buffer.setdefault(k, []).append(np.asarray(frame[k]))

    def save_episode(
        self,
        task: str,
        scene_seed: int | None = None,
        metadata: Mapping[str, MetadataValue] | None = None,
    ) -> int:
        """Commit the buffered frames as one episode; returns its episode index."""
        if not self._buffer:
            raise ValueError("no frames buffered: call add_frame first")
        data = {k: np.stack(v) for k, v in self._buffer.items()}
        self._buffer = {}
        return self.add_episode(Episode(task, data, scene_seed, dict(metadata or {})))

    def discard_episode(self) -> None:
        """Drop the buffered frames (e.g. a failed demonstration)."""
        self._buffer = {}

    # ------------------------------------------------------------------ whole-episode API

    def add_episode(self, episode: Episode) -> int:
        """Validate and atomically commit ``episode``; returns its episode index."""
        if self._lock_fd is None:
            raise RuntimeError("writer is closed")
        if self._broken:
            raise RuntimeError(
                f"a commit to {self.root} failed half-way; close and reopen the writer to finish it"
            )
        own = {k: v for k, v in self.info["features"].items() if k not in layout.DEFAULT_FEATURES}
        validate_episode(episode, own)
        if episode.scene_seed is not None and (episode.task, int(episode.scene_seed)) in self._seeds:
            raise ValueError(
                f"scene seed {episode.scene_seed} of task {episode.task!r} is already recorded in {self.root}"
            )
        expected_meta = self._metadata_columns()
        given_meta = {layout.EPISODE_METADATA_PREFIX + k for k in episode.metadata}
        if expected_meta is not None and given_meta != expected_meta:
            raise ValueError(
                f"episode metadata keys {sorted(given_meta)} differ from the dataset's {sorted(expected_meta)}"
            )

        ep_index = self.num_episodes
        n = episode.length
        from_index = self.num_frames
        new_task = episode.task not in self.tasks
        task_index = self.tasks.get(episode.task, len(self.tasks))
        columns = self._frame_columns(episode, ep_index, from_index, task_index)

        tx = Transaction(self.root)
        try:
            row, data_state = self._stage_data(tx, columns, n)
            video_state = {}
            for key in self.video_keys:
                cols, video_state[key] = self._stage_video(tx, key, episode.data[key], n)
                row.update(cols)
            tasks = {**self.tasks, episode.task: task_index}
            if new_task:
                frame = pd.DataFrame(
                    {"task_index": list(tasks.values())}, index=pd.Index(list(tasks), name="task")
                )
                frame.to_parquet(tx.stage(layout.TASKS_PATH))
            ep_stats = self._episode_stats(episode, columns)
            row.update(_episode_row(episode, ep_index, from_index, ep_stats))
            episodes, _, tables = self._episodes.with_row(
                row, self.info["data_files_size_in_mb"], self.info["chunks_size"]
            )
            for file, table in tables.items():
                pq.write_table(table, tx.stage(layout.episodes_path(*file)), compression="snappy")
            agg = ep_stats if self._stats is None else stats.aggregate([self._stats, ep_stats])
            _write_json(stats.to_json(agg), tx.stage(layout.STATS_PATH))
            info = copy.deepcopy(self.info)
            info["total_episodes"] = ep_index + 1
            info["total_frames"] = from_index + n
            info["total_tasks"] = len(tasks)
            info["splits"] = {"train": f"0:{ep_index + 1}"}
            _write_json(info, tx.stage(layout.INFO_PATH))
            tx.commit()
        except BaseException:
            self._broken = tx.decided
            tx.abort()
            raise
        # The commit is on disk: update the in-memory state to match.
        self.info, self.tasks, self._stats = info, tasks, agg
        self._episodes = episodes
        self._data_file, self._data_table = data_state
        for key, (file, end_s) in video_state.items():
            self._video_files[key], self._video_end_s[key] = file, end_s
        if episode.scene_seed is not None:
            self._seeds.add((episode.task, int(episode.scene_seed)))
        return ep_index

    # ------------------------------------------------------------------ commit pieces

    def _metadata_columns(self) -> set[str] | None:
        """The ``upp/<name>`` metadata columns of the dataset's episodes (None before the first)."""
        last = self._episodes.last_row
        if last is None:
            return None
        prefix = layout.EPISODE_METADATA_PREFIX
        return {k for k in last if k.startswith(prefix) and k != layout.SCENE_SEED_COLUMN}

    def _frame_columns(
        self, episode: Episode, ep_index: int, from_index: int, task_index: int
    ) -> dict[str, np.ndarray]:
        n = episode.length
        frame_index = np.arange(n, dtype=np.int64)
        cols = {
            k: episode.data[k]
            for k, ft in self.info["features"].items()
            if ft["dtype"] != "video" and k not in layout.DEFAULT_FEATURES
        }
        cols.update(
            {
                "timestamp": (frame_index / self.fps).astype(np.float32),
                "frame_index": frame_index,
                "episode_index": np.full(n, ep_index, dtype=np.int64),
                "index": from_index + frame_index,
                "task_index": np.full(n, task_index, dtype=np.int64),
            }
        )
        return cols

    def _stage_data(
        self, tx: Transaction, columns: dict[str, np.ndarray], n: int
    ) -> tuple[dict, tuple[tuple[int, int], pa.Table]]:
        """Stage the data file with the episode's rows appended; returns its episode columns and
        the new (file, table) state."""
        features = self.info["features"]
        table = pa.table({k: _arrow_column(v, features[k]) for k, v in columns.items()})
        file, old = self._data_file, self._data_table
        if old is not None:
            per_frame_mb = old.nbytes / max(old.num_rows, 1) / 2**20
            if (old.nbytes / 2**20) + per_frame_mb * n >= self.info["data_files_size_in_mb"]:
                file, old = layout.next_file(*file, self.info["chunks_size"]), None
        if old is not None:
            table = pa.concat_tables([old, table.cast(old.schema)])
        pq.write_table(table, tx.stage(layout.data_path(self.info, *file)), compression="snappy")
        return {"data/chunk_index": file[0], "data/file_index": file[1]}, (file, table)

    def _stage_video(
        self, tx: Transaction, key: str, frames: np.ndarray, n: int
    ) -> tuple[dict, tuple[tuple[int, int], float]]:
        """Encode the episode and stage camera ``key``'s file with it appended (verified frame by
        frame timestamp); returns its episode columns and the new (file, end time) state."""
        staging = self.root / layout.STAGING_DIR
        segment = staging / f"segment-{uuid.uuid4().hex}.mp4"
        try:
            encode_video(frames, segment, self.fps, self.video)
            file = self._video_files[key]
            # Snap to the frame grid: offsets are k / fps exactly, never an accumulated float sum.
            start_s = round(self._video_end_s[key] * self.fps) / self.fps
            current = self.root / layout.video_path(self.info, key, *file)
            if start_s > 0 and current.exists():
                limit_mb = self.info["video_files_size_in_mb"]
                if (current.stat().st_size + segment.stat().st_size) / 2**20 >= limit_mb:
                    file, start_s = layout.next_file(*file, self.info["chunks_size"]), 0.0
            else:
                start_s = 0.0
            # Verify the episode's own frames (cheap), then the appended file from its index only:
            # demuxing the whole file after every episode would cost O(file size) once more.
            probe = probe_video(segment)
            expected = np.arange(n) / self.fps
            if len(probe.frame_times_s) != n or np.abs(probe.frame_times_s - expected).max() > 1e-6:
                raise RuntimeError(
                    f"{key}: the encoder produced {len(probe.frame_times_s)} frames, not {n} at i/{self.fps} s"
                )
            target = tx.stage(layout.video_path(self.info, key, *file))
            if start_s > 0:
                concat_videos([current, segment], target)
                frames, duration_s = frame_count(target)
                want = round(start_s * self.fps) + n
                if frames != want or abs(duration_s - want / self.fps) > layout.TIMESTAMP_TOLERANCE_S:
                    raise RuntimeError(
                        f"{key}: appending gave {frames} frames over {duration_s:.4f} s, expected {want} frames"
                    )
            else:
                os.replace(segment, target)
            if "info" not in self.info["features"][key]:
                self.info["features"][key]["info"] = probe.info()
        finally:
            segment.unlink(missing_ok=True)
        end_s = start_s + n / self.fps
        cols = {
            f"videos/{key}/chunk_index": file[0],
            f"videos/{key}/file_index": file[1],
            f"videos/{key}/from_timestamp": start_s,
            f"videos/{key}/to_timestamp": end_s,
        }
        return cols, (file, end_s)

    def _episode_stats(self, episode: Episode, columns: dict[str, np.ndarray]) -> dict[str, stats.Stats]:
        out = {k: stats.vector_stats(v.reshape(len(v), -1)) for k, v in columns.items()}
        for key in self.video_keys:
            out[key] = stats.image_stats(episode.data[key])
        return out

    # ------------------------------------------------------------------ closing

    def close(self) -> None:
        """Release the dataset (every added episode is already committed). Idempotent."""
        if self._lock_fd is None:
            return
        self._buffer = {}
        self._release_lock()

    def __enter__(self) -> LeRobotWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()


def _scalar(v: MetadataValue) -> MetadataValue:
    return v.item() if isinstance(v, np.generic) else v


def _episode_row(episode: Episode, ep_index: int, from_index: int, ep_stats: dict[str, stats.Stats]) -> dict:
    """The meta/episodes columns that do not depend on file placement."""
    row = {
        "episode_index": ep_index,
        "tasks": [episode.task],
        "length": episode.length,
        "dataset_from_index": from_index,
        "dataset_to_index": from_index + episode.length,
        layout.SCENE_SEED_COLUMN: None if episode.scene_seed is None else int(episode.scene_seed),
        **{layout.EPISODE_METADATA_PREFIX + k: _scalar(v) for k, v in episode.metadata.items()},
    }
    for feature, st in ep_stats.items():
        for name, value in st.items():
            row[f"stats/{feature}/{name}"] = np.asarray(value).tolist()
    return row
