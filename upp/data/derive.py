"""A new dataset from an existing one with some columns added or replaced (the source untouched).

Used by prompt annotation (``upp.data.annotate``: the prompt column and the annotated tasks) and
by the joint-space -> EE-pose conversion (``upp.arm.dataset``: state and action). Videos and the
other columns are copied as they are; for every new column the data parquet files, the feature in
``meta/info.json``, its per-episode statistics (``meta/episodes``) and its dataset statistics
(``meta/stats.json``) are written in LeRobot's layout. The new dataset is built in a hidden folder
beside ``dst``, validated (``LeRobotReader.validate``), then renamed into place: an interrupted
run leaves no half-written dataset.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from upp.data import layout, stats
from upp.data.reader import LeRobotReader, read_parquet
from upp.fileio import atomic_write_text


def derive_dataset(
    src: Path,
    dst: Path,
    columns: Mapping[str, np.ndarray],
    features: Mapping[str, dict],
    tasks: Sequence[str] | None = None,
) -> Path:
    """Write ``dst``: ``src`` with ``columns[key]`` (N, D) float32, one row per frame in global
    ``index`` order, as feature ``features[key]`` (its info.json entry), and with episode ``e``'s
    task string ``tasks[e]`` when given."""
    reader = LeRobotReader(src)
    reader.validate()
    if Path(dst).exists():
        raise ValueError(f"{dst} exists; a derived dataset is written to a new folder")
    for key, values in columns.items():
        want = (reader.num_frames, int(np.prod(features[key]["shape"])))
        if np.shape(values) != want:
            raise ValueError(f"column {key!r} must have shape {want}, got {np.shape(values)}")
    if tasks is not None and len(tasks) != reader.num_episodes:
        raise ValueError(f"tasks must name {reader.num_episodes} episodes, got {len(tasks)}")
    dst = Path(dst)
    staging = dst.parent / f".{dst.name}.writing-{uuid.uuid4().hex[:8]}"
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copytree(src, staging, ignore=shutil.ignore_patterns(layout.STAGING_DIR))
    try:
        _rewrite(reader, staging, {k: np.asarray(v, np.float32) for k, v in columns.items()}, features, tasks)
        LeRobotReader(staging).validate()
        os.replace(staging, dst)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return dst


def _rewrite(
    reader: LeRobotReader,
    root: Path,
    columns: Mapping[str, np.ndarray],
    features: Mapping[str, dict],
    tasks: Sequence[str] | None,
) -> None:
    task_index = {t: i for i, t in enumerate(dict.fromkeys(tasks))} if tasks is not None else None
    for path in reader.data_files():
        table = read_parquet(path)
        rows = table.column("index").to_numpy()
        for key, values in columns.items():
            flat = pa.array(values[rows].reshape(-1), pa.float32())
            table = set_column(table, key, pa.FixedSizeListArray.from_arrays(flat, values.shape[1]))
        if tasks is not None and task_index is not None:
            ep = table.column("episode_index").to_numpy()
            table = set_column(table, "task_index", pa.array([task_index[tasks[e]] for e in ep], pa.int64()))
        pq.write_table(table.replace_schema_metadata(None), root / path.relative_to(reader.root))
    if task_index is not None:
        index = pd.Index(list(task_index), name="task")
        pd.DataFrame({"task_index": list(task_index.values())}, index=index).to_parquet(
            root / layout.TASKS_PATH
        )
    starts = reader.episodes["dataset_from_index"].to_numpy()
    lengths = reader.episodes["length"].to_numpy()
    ep_stats = {
        key: [stats.vector_stats(values[s : s + n]) for s, n in zip(starts, lengths, strict=True)]
        for key, values in columns.items()
    }
    for path in sorted((reader.root / layout.EPISODES_DIR).glob("*/*.parquet")):
        table = read_parquet(path)
        ep = table.column("episode_index").to_numpy()
        if tasks is not None:
            table = set_column(table, "tasks", pa.array([[tasks[e]] for e in ep], pa.list_(pa.string())))
        for key in columns:
            for name in layout.STAT_NAMES:
                column = [np.asarray(ep_stats[key][e][name]).tolist() for e in ep]
                table = set_column(table, f"stats/{key}/{name}", pa.array(column))
        pq.write_table(table, root / path.relative_to(reader.root))
    all_stats = json.loads((reader.root / layout.STATS_PATH).read_text())
    for key in columns:
        all_stats.update(stats.to_json(stats.aggregate([{key: st} for st in ep_stats[key]])))
    atomic_write_text(root / layout.STATS_PATH, json.dumps(all_stats, indent=4))
    info = json.loads((reader.root / layout.INFO_PATH).read_text())
    merged = {**info["features"], **{k: dict(v) for k, v in features.items()}}
    own = {k: v for k, v in merged.items() if k not in layout.DEFAULT_FEATURES}
    info["features"] = {**own, **{k: v for k, v in merged.items() if k in layout.DEFAULT_FEATURES}}
    if task_index is not None:
        info["total_tasks"] = len(task_index)
    atomic_write_text(root / layout.INFO_PATH, json.dumps(info, indent=4))  # meta/info.json last


def set_column(table: pa.Table, name: str, values: pa.Array) -> pa.Table:
    """``table`` with column ``name`` replaced in place, or added before the default columns
    (``timestamp`` ...) as LeRobot orders them, else at the end."""
    if name in table.column_names:
        return table.set_column(table.column_names.index(name), name, values)
    if "timestamp" in table.column_names:
        return table.add_column(table.column_names.index("timestamp"), name, values)
    return table.append_column(name, values)
