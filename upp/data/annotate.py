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

Every episode needs a prompt when SRC has none. DST is written by ``upp.data.derive`` (built
beside it, validated, renamed into place: an interrupted run leaves no half-written dataset).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping
from pathlib import Path

import cv2
import numpy as np

from upp import keys
from upp.data.derive import derive_dataset
from upp.data.reader import LeRobotReader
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
    key = _table_key(reader, table)
    h, w = (int(v) for v in reader.features[key]["shape"][:2])
    n = reader.num_episodes
    bad = sorted(e for e in prompts if not 0 <= e < n)
    if bad:
        raise ValueError(f"episodes {bad} are not in {src} ({n} episodes)")
    for e, p in prompts.items():
        if tuple(p.image_size) != (w, h):
            raise ValueError(f"episode {e}: the prompt refers to a {p.image_size} image, {key} is {w}x{h}")
    missing = [e for e in range(n) if e not in prompts]
    if missing and prompt_key not in reader.features:
        raise ValueError(
            f"{src} has no {prompt_key!r}: every episode needs a prompt; episodes {missing[:20]} have none"
        )
    if Path(dst).exists():
        raise ValueError(f"--out {dst} exists; annotation writes a new dataset")
    per_episode = np.zeros((n, 4), np.float32)
    if prompt_key in reader.features:
        per_episode[:] = reader.read_columns([prompt_key])[prompt_key][reader.episodes["dataset_from_index"]]
    for e, p in prompts.items():
        per_episode[e] = [*p.u1, *p.u2]
    tasks = [prompts[e].task if e in prompts else t for e, t in enumerate(reader.episode_tasks())]
    feature = {
        "dtype": "float32",
        "shape": [4],
        "names": PROMPT_NAMES,
        "info": {"image_width_px": w, "image_height_px": h},
    }
    rows = np.repeat(per_episode, reader.episodes["length"].to_numpy(), axis=0)  # (N, 4) in index order
    return derive_dataset(src, dst, {prompt_key: rows}, {prompt_key: feature}, tasks)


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
