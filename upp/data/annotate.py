"""Prompt annotation of recorded episodes: ``upp-data annotate``.

A dataset recorded without prompts (teleoperation with LeRobot, the authors' OM-Y recordings)
gets ``observation.prompt`` per episode from a person who looks at the episode's first table frame
and names the skill and the two pixels (u1: the object to push; u2: where to, or the object to
group with, or the direction to singulate along). Two steps:

    upp-data annotate SRC --frames DIR [--table KEY]
        writes DIR/episode_KKK.png (the first table frame of every episode) and DIR/episode_KKK.json
        templates {"task": ..., "u1": [x, y], "u2": [x, y]} to fill in (pixels of that PNG)
    upp-data annotate SRC --out DST [--prompts DIR] [--prompt K TASK U1X U1Y U2X U2Y ...] [--table KEY]
        writes DST: SRC with the prompt column added (or replaced for the annotated episodes) and
        each annotated episode's task string set to its skill; SRC is never modified

Every episode needs a prompt when SRC has none. DST is built in a hidden folder beside it and
renamed into place when complete, so an interrupted run leaves no half-written dataset.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import uuid
from collections.abc import Mapping
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from upp import keys
from upp.data import layout, stats
from upp.data.reader import LeRobotReader, read_parquet
from upp.fileio import atomic_write_text
from upp.prompt import TASKS, Prompt

PROMPT_NAMES = ["u1x_px", "u1y_px", "u2x_px", "u2y_px"]


def _table_key(reader: LeRobotReader, key: str | None) -> str:
    key = key or keys.IMAGE_TABLE
    if key not in reader.camera_keys:
        raise ValueError(f"--table {key!r} is not a camera of {reader.root}; have {reader.camera_keys}")
    return key


def save_first_frames(src: Path, out_dir: Path, table: str | None = None) -> list[Path]:
    """``out_dir/episode_KKK.png`` (the first table frame) and a ``.json`` prompt template per episode
    (an existing template is kept). Returns the PNG paths."""
    reader = LeRobotReader(src)
    key = _table_key(reader, table)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for e, task in enumerate(reader.episode_tasks()):
        frame = next(reader.episode_frames(key, e))
        png = out_dir / f"episode_{e:03d}.png"
        if not cv2.imwrite(str(png), cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {png}")
        template = png.with_suffix(".json")
        if not template.exists():
            atomic_write_text(
                template, json.dumps({"task": task, "u1": [None, None], "u2": [None, None]}, indent=2) + "\n"
            )
        paths.append(png)
    return paths


def read_prompt_files(folder: Path, image_size: tuple[int, int]) -> dict[int, Prompt]:
    """The filled-in ``episode_KKK.json`` files of ``folder`` (templates with null pixels are skipped)."""
    out: dict[int, Prompt] = {}
    for path in sorted(folder.glob("episode_*.json")):
        try:
            episode = int(path.stem.removeprefix("episode_"))
            obj = json.loads(path.read_text())
        except (ValueError, json.JSONDecodeError) as e:
            raise ValueError(f"{path}: not an episode_KKK.json prompt file ({e})") from e
        if None in (*obj.get("u1", [None]), *obj.get("u2", [None])):
            continue
        out[episode] = _prompt(obj.get("task"), obj["u1"], obj["u2"], image_size, str(path))
    return out


def _prompt(task: object, u1: object, u2: object, image_size: tuple[int, int], where: str) -> Prompt:
    if task not in TASKS:
        raise ValueError(f"{where}: task must be one of {list(TASKS)}, got {task!r}")
    try:
        return Prompt(str(task), tuple(map(float, u1)), tuple(map(float, u2)), image_size)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: bad prompt ({e})") from e


def annotate(
    src: Path,
    dst: Path,
    prompts: Mapping[int, Prompt],
    table: str | None = None,
    prompt_key: str = keys.PROMPT,
) -> Path:
    """Write ``dst``: ``src`` with ``prompts[e]`` as episode ``e``'s prompt and skill (see the module
    docstring). Raises ValueError naming the episodes without one when ``src`` has no prompts."""
    reader = LeRobotReader(src)
    reader.validate()
    key = _table_key(reader, table)
    h, w = (int(v) for v in reader.features[key]["shape"][:2])
    n = reader.num_episodes
    bad = sorted(e for e in prompts if not 0 <= e < n)
    if bad:
        raise ValueError(f"episodes {bad} are not in {src} ({n} episodes)")
    for e, p in prompts.items():
        if tuple(p.image_size) != (w, h):
            raise ValueError(f"episode {e}: the prompt refers to a {p.image_size} image, {key} is {w}x{h}")
    has_prompt = prompt_key in reader.features
    missing = [e for e in range(n) if e not in prompts]
    if missing and not has_prompt:
        raise ValueError(
            f"{src} has no {prompt_key!r}: every episode needs a prompt; episodes {missing[:20]} have none"
        )
    if dst.exists():
        raise ValueError(f"--out {dst} exists; annotation writes a new dataset")
    staging = dst.parent / f".{dst.name}.annotating-{uuid.uuid4().hex[:8]}"
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copytree(src, staging, ignore=shutil.ignore_patterns(layout.STAGING_DIR))
    try:
        _rewrite(reader, staging, prompts, prompt_key, (w, h))
        LeRobotReader(staging).validate()
        os.replace(staging, dst)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return dst


def _rewrite(
    reader: LeRobotReader, root: Path, prompts: Mapping[int, Prompt], key: str, size: tuple[int, int]
) -> None:
    old_tasks = reader.episode_tasks()
    tasks = [prompts[e].task if e in prompts else t for e, t in enumerate(old_tasks)]
    task_index = {t: i for i, t in enumerate(dict.fromkeys(tasks))}
    per_episode = np.zeros((reader.num_episodes, 4), np.float32)
    if key in reader.features:
        per_episode[:] = reader.read_columns([key])[key][reader.episodes["dataset_from_index"].to_numpy()]
    for e, p in prompts.items():
        per_episode[e] = [*p.u1, *p.u2]
    for path in reader.data_files():
        out = root / path.relative_to(reader.root)
        table = read_parquet(path)
        ep = table.column("episode_index").to_numpy()
        values = pa.FixedSizeListArray.from_arrays(pa.array(per_episode[ep].reshape(-1), pa.float32()), 4)
        table = _set_column(table, key, values)
        table = _set_column(table, "task_index", pa.array([task_index[tasks[e]] for e in ep], pa.int64()))
        pq.write_table(table.replace_schema_metadata(None), out)
    frame = pd.DataFrame(
        {"task_index": list(task_index.values())}, index=pd.Index(list(task_index), name="task")
    )
    frame.to_parquet(root / layout.TASKS_PATH)
    ep_stats = {}
    for path in sorted((reader.root / layout.EPISODES_DIR).glob("*/*.parquet")):
        table = read_parquet(path)
        ep = table.column("episode_index").to_numpy()
        table = _set_column(table, "tasks", pa.array([[tasks[e]] for e in ep], pa.list_(pa.string())))
        lengths = table.column("length").to_numpy()
        for e, length in zip(ep, lengths, strict=True):
            ep_stats[int(e)] = stats.vector_stats(np.repeat(per_episode[e][None], int(length), axis=0))
        for name in layout.STAT_NAMES:
            column = [np.asarray(ep_stats[int(e)][name]).tolist() for e in ep]
            table = _set_column(table, f"stats/{key}/{name}", pa.array(column))
        pq.write_table(table, root / path.relative_to(reader.root))
    info = json.loads((reader.root / layout.INFO_PATH).read_text())
    info["features"][key] = {
        "dtype": "float32",
        "shape": [4],
        "names": PROMPT_NAMES,
        "info": {"image_width_px": size[0], "image_height_px": size[1]},
    }
    info["total_tasks"] = len(task_index)
    all_stats = json.loads((reader.root / layout.STATS_PATH).read_text())
    all_stats[key] = stats.to_json(
        {key: stats.aggregate([{key: ep_stats[e]} for e in sorted(ep_stats)])[key]}
    )[key]
    atomic_write_text(root / layout.STATS_PATH, json.dumps(all_stats, indent=4))
    atomic_write_text(root / layout.INFO_PATH, json.dumps(info, indent=4))  # meta/info.json last


def _set_column(table: pa.Table, name: str, values: pa.Array) -> pa.Table:
    if name in table.column_names:
        return table.set_column(table.column_names.index(name), name, values)
    return table.append_column(name, values)


# ---------------------------------------------------------------------- command line


def add_annotate_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("annotate", help="add prompts to recorded episodes (a new dataset)")
    p.add_argument("path", type=Path, help="the source dataset (never modified)")
    p.add_argument(
        "--frames", type=Path, help="write each episode's first table frame + a JSON template here"
    )
    p.add_argument("--out", type=Path, help="the new, annotated dataset")
    p.add_argument("--prompts", type=Path, help="a folder of filled-in episode_KKK.json files")
    p.add_argument(
        "--prompt",
        nargs=6,
        action="append",
        default=[],
        metavar=("EPISODE", "TASK", "U1X", "U1Y", "U2X", "U2Y"),
        help="one episode's prompt, pixels of its first table frame (repeatable)",
    )
    p.add_argument("--table", help=f"the table camera the pixels refer to (default {keys.IMAGE_TABLE})")


def run_annotate(args: argparse.Namespace) -> int:
    """``upp-data annotate``: ``--frames`` and/or ``--out`` (see the module docstring)."""
    if args.frames is None and args.out is None:
        raise ValueError("annotate needs --frames DIR (to look) and/or --out DST (to write)")
    if args.frames is not None:
        for path in save_first_frames(args.path, args.frames, args.table):
            print(path)
    if args.out is None:
        return 0
    reader = LeRobotReader(args.path)
    h, w = reader.features[_table_key(reader, args.table)]["shape"][:2]
    size = (int(w), int(h))
    prompts = read_prompt_files(args.prompts, size) if args.prompts is not None else {}
    for episode, task, *px in args.prompt:
        try:
            e = int(episode)
        except ValueError as err:
            raise ValueError(f"--prompt: EPISODE must be an integer, got {episode!r}") from err
        prompts[e] = _prompt(task, px[:2], px[2:], size, f"--prompt {episode}")
    print(annotate(args.path, args.out, prompts, args.table))
    return 0
