"""``upp-data``: inspect LeRobot v3.0 datasets, whoever wrote them.

    upp-data check PATH [--decode]                  validate; print episodes, frames, fps, features, skills
    upp-data show PATH --episode K --out FILE       an mp4 (table | wrist, prompt drawn) or a PNG contact sheet
    upp-data annotate PATH --frames DIR | --out NEW [--prompts DIR] [--prompt K TASK X1 Y1 X2 Y2]
                                                    add prompts to recorded episodes (upp.data.annotate)
    upp-data check PATH --for OVERRIDES             can it train that upp-train preset? (upp.data_cli)

Exit status 0 when the dataset is valid, 1 with a message naming the file and the problem otherwise.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from upp import keys
from upp.data.annotate import add_annotate_parser, run_annotate
from upp.data.reader import DatasetError, LeRobotReader
from upp.data.windows import prompt_image_size
from upp.prompt import TASKS, Prompt


def summary(reader: LeRobotReader) -> str:
    """A human-readable description of the dataset."""
    info = reader.info
    n_videos = len(list(reader.root.glob("videos/*/*/*.mp4")))
    size_mb = sum(p.stat().st_size for p in reader.root.rglob("*") if p.is_file()) / 2**20
    seconds = reader.num_frames / reader.fps
    duration = f"{seconds / 60:.1f} min" if seconds >= 120 else f"{seconds:.1f} s"
    lines = [
        f"dataset   {reader.root}",
        f"format    LeRobot {info['codebase_version']}, robot_type={info.get('robot_type')}",
        f"episodes  {reader.num_episodes}",
        f"frames    {reader.num_frames} ({duration} at {reader.fps} fps)",
        "tasks     " + ", ".join(f"{t}: {n}" for t, n in sorted(reader.task_counts().items())),
        f"files     {len(reader.data_files())} data parquet, {n_videos} mp4, {size_mb:.1f} MB on disk",
    ]
    if keys.PROMPT in reader.features:
        w, h = prompt_image_size(reader)
        lines.append(f"prompts   pixels on a {w}x{h} table image")
    lines.append("features")
    for key, ft in reader.features.items():
        extra = ""
        if ft["dtype"] == "video":
            vi = ft.get("info", {})
            extra = f"  {vi.get('video.codec', '?')} {vi.get('video.pix_fmt', '?')}"
        lines.append(f"  {key:<32} {ft['dtype']:<8} {list(ft['shape'])}{extra}")
    return "\n".join(lines)


def _episode_prompt(reader: LeRobotReader, episode: int) -> Prompt | None:
    task = reader.episode_tasks()[episode]
    if keys.PROMPT not in reader.features or task not in TASKS:
        return None
    start = int(reader.episodes["dataset_from_index"][episode])
    u = reader.read_columns([keys.PROMPT])[keys.PROMPT][start]
    return Prompt(task, (float(u[0]), float(u[1])), (float(u[2]), float(u[3])), prompt_image_size(reader))


def _annotated_frames(reader: LeRobotReader, episode: int) -> list[np.ndarray]:
    """Per frame: the table image with the prompt drawn, next to the wrist image (if any)."""
    from upp.viz import draw_prompt

    prompt = _episode_prompt(reader, episode)
    cams = [c for c in keys.CAMERAS if c in reader.camera_keys] or reader.camera_keys[:1]
    if not cams:
        raise DatasetError(reader.root, "has no camera to show")
    streams = [list(reader.episode_frames(c, episode)) for c in cams]
    frames = []
    for i, views in enumerate(zip(*streams, strict=True)):
        table = (
            draw_prompt(views[0], prompt)
            if prompt is not None and cams[0] == keys.IMAGE_TABLE
            else views[0].copy()
        )
        h = table.shape[0]
        rest = [
            cv2.resize(v, (round(v.shape[1] * h / v.shape[0]), h), interpolation=cv2.INTER_AREA)
            for v in views[1:]
        ]
        frame = np.concatenate([table, *rest], axis=1)
        cv2.putText(frame, f"{i}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        frames.append(np.ascontiguousarray(frame))
    return frames


def contact_sheet(frames: Sequence[np.ndarray], n: int = 12, columns: int = 3) -> np.ndarray:
    """Up to ``n`` evenly spaced frames tiled ``columns`` wide (RGB uint8)."""
    pick = np.unique(np.round(np.linspace(0, len(frames) - 1, min(n, len(frames)))).astype(int))
    tiles = [frames[i] for i in pick]
    rows = -(-len(tiles) // columns)
    h, w = tiles[0].shape[:2]
    gap = 2  # px of black between tiles
    sheet = np.zeros((rows * (h + gap) - gap, columns * (w + gap) - gap, 3), np.uint8)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, columns)
        sheet[r * (h + gap) : r * (h + gap) + h, c * (w + gap) : c * (w + gap) + w] = tile
    return sheet


def show(root: Path, episode: int, out: Path) -> Path:
    """Write episode ``episode`` of ``root`` to ``out`` (.mp4 video or .png contact sheet)."""
    reader = LeRobotReader(root)
    if not 0 <= episode < reader.num_episodes:
        raise ValueError(f"episode must be in [0, {reader.num_episodes}), got {episode}")
    frames = _annotated_frames(reader, episode)
    suffix = out.suffix.lower()
    if suffix == ".mp4":
        from upp.viz import write_video

        even = [f[: f.shape[0] // 2 * 2, : f.shape[1] // 2 * 2] for f in frames]
        return write_video(out, even, fps=reader.fps)
    if suffix == ".png":
        out.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(out), cv2.cvtColor(contact_sheet(frames), cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {out}")
        return out
    raise ValueError(f"--out must end in .mp4 or .png, got {out.name!r}")


def build_parser(
    extend_check: Callable[[argparse.ArgumentParser], None] | None = None,
    extend_commands: Callable[[argparse._SubParsersAction], None] | None = None,
) -> argparse.ArgumentParser:
    """The ``upp-data`` parser; ``extend_check`` adds options to ``check`` and ``extend_commands``
    more commands (``upp.data_cli``'s ``--for`` and ``convert-joints``)."""
    parser = argparse.ArgumentParser(prog="upp-data", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="validate a dataset and print its summary")
    check.add_argument("path", type=Path)
    check.add_argument("--decode", action="store_true", help="also decode every frame (slow)")
    if extend_check is not None:
        extend_check(check)
    sh = sub.add_parser("show", help="write one episode as an mp4 or a PNG contact sheet")
    sh.add_argument("path", type=Path)
    sh.add_argument("--episode", type=int, required=True)
    sh.add_argument("--out", type=Path, required=True, help="FILE.mp4 or FILE.png")
    add_annotate_parser(sub)
    if extend_commands is not None:
        extend_commands(sub)
    return parser


def check(path: Path, decode: bool) -> LeRobotReader:
    """Validate the dataset at ``path`` and print its summary (:class:`DatasetError` if invalid)."""
    reader = LeRobotReader(path)
    reader.validate(decode=decode)
    print(summary(reader))
    stored = f", {len(reader.image_keys)} camera(s) as images in the parquet" if reader.image_keys else ""
    print(
        "OK: every data and video file matches the metadata"
        + (f" (all frames decoded{stored})" if decode else "")
    )
    return reader


def run(args: argparse.Namespace) -> int:
    """Run a parsed ``upp-data`` command; exit status 0, or 1 with the problem on stderr."""
    try:
        if args.command == "check":
            check(args.path, args.decode)
        elif args.command == "annotate":
            return run_annotate(args)
        else:
            print(show(args.path, args.episode, args.out))
    except (DatasetError, ValueError, KeyError) as e:
        print(f"upp-data {args.command}: error: {e}", file=sys.stderr)
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
