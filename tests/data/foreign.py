"""Datasets in LeRobot's layout that do not look like upp's: made from a copy of the LeRobot-written
fixture (``fixtures/lerobot_v3_tiny``, recorded by LeRobot 0.4.4) by rewriting its metadata and
parquet files the way LeRobot itself would have written them for those features (feature keys in
``meta/info.json``, ``meta/stats.json`` and the ``videos/<key>/...`` / ``stats/<key>/...`` episode
columns; tasks in ``meta/tasks.parquet``, the episodes' ``tasks`` and the frames' ``task_index``).
Every result passes upp's validator (``LeRobotReader.validate``), which checks LeRobot's layout.

Only a different frame rate needs re-encoded videos: :func:`upp_dataset_at_fps` writes it with
upp's own writer (whose datasets LeRobot 0.4.4 opens, window for window, ``test_lerobot_compat``).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from tests.data.conftest import LEROBOT_FIXTURE, frames_for
from upp import keys
from upp.data import layout
from upp.data.episode import Episode, push_features
from upp.data.reader import LeRobotReader
from upp.data.writer import LeRobotWriter
from upp.prompt import Prompt


def copy_fixture(dst: Path) -> Path:
    return Path(shutil.copytree(LEROBOT_FIXTURE, dst))


def _edit_json(path: Path, edit: Callable[[dict], None]) -> None:
    obj = json.loads(path.read_text())
    edit(obj)
    path.write_text(json.dumps(obj, indent=4))


def _edit_parquets(files: list[Path], edit: Callable[[pa.Table], pa.Table]) -> None:
    for path in files:
        pq.write_table(edit(pq.read_table(path)).replace_schema_metadata(None), path)


def _episode_files(root: Path) -> list[Path]:
    return sorted((root / layout.EPISODES_DIR).glob("*/*.parquet"))


def _data_files(root: Path) -> list[Path]:
    return sorted((root / layout.DATA_DIR).glob("*/*.parquet"))


def rename_features(root: Path, renames: Mapping[str, str]) -> Path:
    """Rename features (cameras included: their video folders and episode columns move too)."""

    def columns(table: pa.Table) -> pa.Table:
        names = []
        for name in table.column_names:
            for old, new in renames.items():
                for prefix in ("videos/", "stats/", ""):
                    if name == prefix + old or name.startswith(prefix + old + "/"):
                        name = prefix + new + name[len(prefix + old) :]
                        break
            names.append(name)
        return table.rename_columns(names)

    def features(info: dict) -> None:
        info["features"] = {renames.get(k, k): v for k, v in info["features"].items()}

    _edit_json(root / layout.INFO_PATH, features)
    _edit_json(root / layout.STATS_PATH, lambda s: s.update({renames.get(k, k): s.pop(k) for k in list(s)}))
    _edit_parquets(_episode_files(root) + _data_files(root), columns)
    for old, new in renames.items():
        if (root / layout.VIDEO_DIR / old).is_dir():
            (root / layout.VIDEO_DIR / old).rename(root / layout.VIDEO_DIR / new)
    return root


def copy_camera(root: Path, src: str, dst: str) -> Path:
    """Add camera ``dst`` holding the same video files as ``src`` (a third view)."""
    shutil.copytree(root / layout.VIDEO_DIR / src, root / layout.VIDEO_DIR / dst)

    def columns(table: pa.Table) -> pa.Table:
        for name in list(table.column_names):
            for prefix in ("videos/", "stats/"):
                if name.startswith(prefix + src + "/"):
                    table = table.append_column(prefix + dst + name[len(prefix + src) :], table.column(name))
        return table

    _edit_json(root / layout.INFO_PATH, lambda i: i["features"].update({dst: i["features"][src]}))
    _edit_json(root / layout.STATS_PATH, lambda s: s.update({dst: s[src]}))
    _edit_parquets(_episode_files(root), columns)
    return root


def drop_feature(root: Path, key: str) -> Path:
    """Remove a non-video feature (data column, info, stats, per-episode stats)."""

    def columns(table: pa.Table) -> pa.Table:
        return table.drop_columns(
            [n for n in table.column_names if n == key or n.startswith(f"stats/{key}/")]
        )

    _edit_json(root / layout.INFO_PATH, lambda i: i["features"].pop(key))
    _edit_json(root / layout.STATS_PATH, lambda s: s.pop(key))
    _edit_parquets(_episode_files(root) + _data_files(root), columns)
    return root


def set_tasks(root: Path, tasks: list[str]) -> Path:
    """Give episode ``e`` the task string ``tasks[e]`` (free text, as LeRobot records it)."""
    index = {t: i for i, t in enumerate(dict.fromkeys(tasks))}
    frame = pd.DataFrame({"task_index": list(index.values())}, index=pd.Index(list(index), name="task"))
    frame.to_parquet(root / layout.TASKS_PATH)

    def episodes(table: pa.Table) -> pa.Table:
        ep = table.column("episode_index").to_numpy()
        col = pa.array([[tasks[e]] for e in ep], pa.list_(pa.string()))
        return table.set_column(table.column_names.index("tasks"), "tasks", col)

    def data(table: pa.Table) -> pa.Table:
        ep = table.column("episode_index").to_numpy()
        col = pa.array([index[tasks[e]] for e in ep], pa.int64())
        return table.set_column(table.column_names.index("task_index"), "task_index", col)

    _edit_json(root / layout.INFO_PATH, lambda i: i.update(total_tasks=len(index)))
    _edit_parquets(_episode_files(root), episodes)
    _edit_parquets(_data_files(root), data)
    return root


def set_vectors(root: Path, values: Mapping[str, tuple[np.ndarray, list[str]]]) -> Path:
    """Replace each vector feature ``key`` by ``values[key] = (array (N, D) in index order, names)``."""

    def data(table: pa.Table) -> pa.Table:
        rows = table.column("index").to_numpy()
        for key, (array, names) in values.items():
            flat = pa.array(np.asarray(array, np.float32)[rows].reshape(-1), pa.float32())
            table = table.set_column(
                table.column_names.index(key), key, pa.FixedSizeListArray.from_arrays(flat, len(names))
            )
        return table

    def features(info: dict) -> None:
        for key, (_, names) in values.items():
            info["features"][key].update(shape=[len(names)], names=list(names))

    _edit_json(root / layout.INFO_PATH, features)
    _edit_parquets(_data_files(root), data)
    return root


def reshape_vectors(root: Path, names: Mapping[str, list[str]]) -> Path:
    """Give each vector feature ``key`` the width ``len(names[key])`` (its values cycled) and those
    names: e.g. LeRobot's 9-D ``observation.environment_state``."""
    columns = LeRobotReader(root).read_columns(list(names))
    return set_vectors(
        root, {k: (np.resize(columns[k].T, (len(n), len(columns[k]))).T, n) for k, n in names.items()}
    )


OMY_JOINT_NAMES = [f"joint{j}" for j in range(1, 7)] + ["rh_r1_joint", "rh_l1_joint"]
"""8-D joint state of an OM-Y recording: six arm joints and the gripper's two finger joints."""


def joint_space(root: Path) -> Path:
    """State and action as the OM-Y's 8-D joint positions (rad): frame i of episode e at the
    simulator's home pose turned by ``0.01 i`` about joint 1 and ``0.02 e`` about joint 6."""
    from upp.arm.kinematics import Q_SIM_HOME

    reader = LeRobotReader(root)
    ep = np.repeat(np.arange(reader.num_episodes), reader.episodes["length"].to_numpy())
    frame = np.concatenate([np.arange(n) for n in reader.episodes["length"].to_numpy()])
    q = np.zeros((reader.num_frames, 8))
    q[:, :6] = Q_SIM_HOME
    q[:, 0] += 0.01 * frame
    q[:, 5] += 0.02 * ep
    q[:, 6:] = 0.5
    return set_vectors(root, {keys.STATE: (q, OMY_JOINT_NAMES), keys.ACTION: (q + 0.005, OMY_JOINT_NAMES)})


def images_in_parquet(root: Path) -> Path:
    """The cameras stored inside the data parquet as PNG images (LeRobot's ``use_videos=False``:
    dtype ``image``, a ``{bytes, path}`` struct per frame, no videos, ``video_path`` null)."""
    reader = LeRobotReader(root)
    cams = reader.video_keys
    png: dict[str, dict[int, bytes]] = {c: {} for c in cams}
    for cam in cams:
        for e in range(reader.num_episodes):
            start = int(reader.episodes["dataset_from_index"][e])
            for i, frame in enumerate(reader.episode_frames(cam, e)):
                png[cam][start + i] = cv2.imencode(".png", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))[
                    1
                ].tobytes()
    struct = pa.struct([("bytes", pa.binary()), ("path", pa.string())])

    def data(table: pa.Table) -> pa.Table:
        index = table.column("index").to_numpy()
        for cam in cams:
            col = pa.array([{"bytes": png[cam][int(i)], "path": None} for i in index], struct)
            table = table.append_column(cam, col)
        return table

    def episodes(table: pa.Table) -> pa.Table:
        return table.drop_columns([n for n in table.column_names if n.startswith("videos/")])

    def info_edit(info: dict) -> None:
        info["video_path"] = None
        for cam in cams:
            info["features"][cam]["dtype"] = "image"
            info["features"][cam].pop("info", None)

    _edit_parquets(_data_files(root), data)
    _edit_parquets(_episode_files(root), episodes)
    _edit_json(root / layout.INFO_PATH, info_edit)
    shutil.rmtree(root / layout.VIDEO_DIR)
    return root


def corrupt_image(root: Path, key: str, episode: int, frame: int) -> Path:
    """Replace one stored image's bytes by bytes that are no image; returns the file (relative)."""
    for path in _data_files(root):
        table = pq.read_table(path)
        hit = (table.column("episode_index").to_numpy() == episode) & (
            table.column("frame_index").to_numpy() == frame
        )
        if hit.any():
            cells = table.column(key).to_pylist()
            cells[int(np.flatnonzero(hit)[0])] = {"bytes": b"not a png", "path": None}
            col = pa.array(cells, table.schema.field(key).type)
            pq.write_table(table.set_column(table.column_names.index(key), key, col), path)
            return path.relative_to(root)
    raise ValueError(f"{root} has no frame {frame} of episode {episode}")


HW = (48, 64)


def upp_dataset_at_fps(root: Path, fps: int, seconds: list[float], tasks: list[str] | None = None) -> Path:
    """Episodes of ``seconds`` duration (of skill ``tasks[e]``, default displacement) recorded at
    ``fps`` by upp's writer, whose values carry
    their source time: ``state[0] = action[1] = t`` (s) and ``state[1] = 100 * episode``; the
    table image of frame i is :func:`frames_for` (episode, ...)[i]."""
    with LeRobotWriter(root, push_features(HW, HW), fps=fps) as writer:
        for e, duration in enumerate(seconds):
            n = round(duration * fps) + 1
            t = np.arange(n) / fps
            state = np.zeros((n, 7), np.float32)
            state[:, 0], state[:, 1], state[:, 3] = t, 100 * e, 1.0  # identity quaternion
            action = state.copy()
            action[:, 0], action[:, 1] = 0.0, t
            table = frames_for(e, n, HW)
            writer.add_episode(
                Episode.push(
                    Prompt(tasks[e] if tasks else "displacement", (10.0, 20.0), (30.0, 40.0), (HW[1], HW[0])),
                    table=table,
                    wrist=table[:, ::-1].copy(),
                    state=state,
                    action=action,
                    env_state=np.zeros((n, keys.ENV_STATE_DIM), np.float32),
                    scene_seed=e,
                )
            )
    return root
