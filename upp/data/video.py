"""Video encoding, lossless concatenation, probing and timestamp-checked decoding with PyAV.

Frame ``i`` of a file sits at ``i / fps`` seconds (pts in the stream's time base). Episodes share one
mp4 per camera: an episode is encoded on its own, then appended to the camera's current file by
copying packets (no re-encoding) with their timestamps shifted by the frames already there.

Codec choice (``VideoOptions.codec``): ``libsvtav1`` (AV1, LeRobot's default) is the default. On
rendered 320x240 PushEnv frames (``scripts/bench_data.py``) both encoders run at ~700 frames/s on
one core here (SVT-AV1 preset 12, x264 ``veryfast``); at equal quality AV1 files are 20-25% smaller
(crf 30: 38.6 dB, 1.5 kB/frame; H.264 needs crf 20 for 38.5 dB at 2.0 kB/frame); both decode at
2000+ frames/s, which matters little since training decodes once into the frame cache. AV1 is also
what LeRobot's tools write and expect. ``h264`` (libx264) is there for players without AV1.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np

# SVT-AV1 prints its banner on stderr for every encoder it opens unless told otherwise.
os.environ.setdefault("SVT_LOG", "1")
logging.getLogger("libav").setLevel(logging.ERROR)

CODECS: tuple[str, ...] = ("libsvtav1", "h264")


class VideoError(RuntimeError):
    """A video file is unreadable, truncated, or its frames are not where the metadata says."""


@dataclass(frozen=True)
class VideoOptions:
    """How camera frames are encoded. Defaults are LeRobot's (AV1, yuv420p, g=2, crf=30, preset 12).

    ``gop`` (keyframe interval) 2 keeps random access cheap for readers that seek per sample.
    """

    codec: str = "libsvtav1"
    crf: int = 30
    gop: int = 2
    preset: int | None = None  # libsvtav1: 0-13 (default 12); h264: ignored (x264 'veryfast')
    pix_fmt: str = "yuv420p"
    threads: int | None = None

    def __post_init__(self) -> None:
        if self.codec not in CODECS:
            raise ValueError(f"video codec must be one of {list(CODECS)}, got {self.codec!r}")
        if not 0 <= self.crf <= 63:
            raise ValueError(f"crf must be in [0, 63], got {self.crf}")
        if self.gop < 1:
            raise ValueError(f"gop must be >= 1, got {self.gop}")
        if self.pix_fmt != "yuv420p":
            raise ValueError(f"pix_fmt must be 'yuv420p' (what LeRobot reads back), got {self.pix_fmt!r}")

    def stream_options(self) -> dict[str, str]:
        opts = {"g": str(self.gop), "crf": str(self.crf)}
        if self.codec == "libsvtav1":
            opts["preset"] = str(12 if self.preset is None else self.preset)
            if self.threads is not None:
                opts["svtav1-params"] = f"lp={self.threads}"
        else:
            opts["preset"] = "veryfast"
            if self.threads is not None:
                opts["threads"] = str(self.threads)
        return opts


def encode_video(frames: np.ndarray, path: Path, fps: int, options: VideoOptions) -> None:
    """Encode ``frames`` (T, H, W, 3) uint8 RGB to ``path`` with frame i at pts i / fps."""
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"frames must be (T, H, W, 3) uint8, got {frames.shape} {frames.dtype}")
    t, h, w, _ = frames.shape
    if t == 0:
        raise ValueError("cannot encode a video without frames")
    if h % 2 or w % 2:
        raise ValueError(f"yuv420p needs even height and width, got {h}x{w}")
    with av.open(str(path), "w", format="mp4", options={"movflags": "faststart"}) as container:
        stream = container.add_stream(options.codec, rate=fps, options=options.stream_options())
        stream.width, stream.height, stream.pix_fmt = w, h, options.pix_fmt
        for i in range(t):
            frame = av.VideoFrame.from_ndarray(frames[i], format="rgb24")
            frame.pts = i
            container.mux(stream.encode(frame))
        container.mux(stream.encode())


def concat_videos(inputs: Sequence[Path], output: Path) -> None:
    """Concatenate mp4 files of one codec and size into ``output`` without re-encoding: packets of
    each input are shifted by the duration of the inputs before it."""
    if not inputs:
        raise ValueError("nothing to concatenate")
    with av.open(str(output), "w", format="mp4", options={"movflags": "faststart"}) as out:
        out_stream = None
        offset: Fraction = Fraction(0)  # seconds
        for path in inputs:
            with _open(path) as src:
                stream = src.streams.video[0]
                if out_stream is None:
                    out_stream = out.add_stream_from_template(stream, opaque=True)
                    out_stream.time_base = stream.time_base
                shift = offset / stream.time_base
                if shift.denominator != 1:
                    raise VideoError(f"{path}: time base {stream.time_base} cannot express offset {offset} s")
                for packet in src.demux(stream):
                    if packet.dts is None:
                        continue
                    packet.pts += int(shift)
                    packet.dts += int(shift)
                    packet.stream = out_stream
                    out.mux(packet)
                if stream.duration is None:
                    raise VideoError(f"{path}: stream has no duration")
                offset += stream.duration * stream.time_base


@dataclass(frozen=True)
class VideoProbe:
    """What a file holds, from its packets (no decoding)."""

    width: int
    height: int
    codec: str
    pix_fmt: str
    fps: int
    frame_times_s: np.ndarray  # (N,) sorted presentation times of every frame

    def info(self) -> dict:
        """LeRobot's ``features[key]["info"]`` entry for this file."""
        return {
            "video.height": self.height,
            "video.width": self.width,
            "video.codec": self.codec,
            "video.pix_fmt": self.pix_fmt,
            "video.is_depth_map": False,
            "video.fps": self.fps,
            "video.channels": 3,
            "has_audio": False,
        }


def probe_video(path: Path) -> VideoProbe:
    """Read a file's stream parameters and every packet's timestamp (fast: demux only)."""
    with _open(path) as container:
        if not container.streams.video:
            raise VideoError(f"{path}: no video stream")
        stream = container.streams.video[0]
        try:
            pts = [p.pts for p in container.demux(stream) if p.pts is not None and p.size > 0]
        except av.error.FFmpegError as e:
            raise VideoError(f"{path}: truncated or corrupt video ({e})") from e
        tb = stream.time_base
        times = np.sort(np.array([float(p * tb) for p in pts], dtype=np.float64))
        ctx = stream.codec_context
        return VideoProbe(
            width=ctx.width,
            height=ctx.height,
            codec=ctx.codec.canonical_name,
            pix_fmt=ctx.pix_fmt or "",
            fps=round(float(stream.base_rate or stream.average_rate or 0)),
            frame_times_s=times,
        )


def frame_count(path: Path) -> tuple[int, float]:
    """(number of frames, duration in seconds) from the container's index, without demuxing."""
    with _open(path) as container:
        stream = container.streams.video[0]
        if stream.duration is None or not stream.frames:
            raise VideoError(f"{path}: the container does not index its frames")
        return int(stream.frames), float(stream.duration * stream.time_base)


def decode_video(
    path: Path,
    start_s: float,
    n_frames: int,
    fps: int,
    *,
    size_hw: tuple[int, int] | None = None,
    tolerance_s: float = 1e-4,
) -> Iterator[np.ndarray]:
    """Yield ``n_frames`` frames (H, W, 3) uint8 RGB at ``start_s + i / fps``, in order, resized to
    ``size_hw`` (INTER_AREA) if given. Raises :class:`VideoError` if a frame is missing or off its
    timestamp by more than ``tolerance_s``."""
    expected = 0
    with _open(path) as container:
        stream = container.streams.video[0]
        stream.thread_type = "AUTO"
        if start_s > 0:
            container.seek(int(start_s / stream.time_base), stream=stream, backward=True, any_frame=False)
        try:
            for frame in container.decode(stream):
                t = float(frame.pts * stream.time_base)
                want = start_s + expected / fps
                if t < want - tolerance_s:
                    continue  # before the episode (decoded from the preceding keyframe)
                if abs(t - want) > tolerance_s:
                    raise VideoError(
                        f"{path}: expected a frame at {want:.4f} s (frame {expected} of the range), "
                        f"found one at {t:.4f} s"
                    )
                rgb = frame.to_ndarray(format="rgb24")
                if size_hw is not None and rgb.shape[:2] != tuple(size_hw):
                    rgb = cv2.resize(rgb, (size_hw[1], size_hw[0]), interpolation=cv2.INTER_AREA)
                yield rgb
                expected += 1
                if expected == n_frames:
                    return
        except av.error.FFmpegError as e:
            raise VideoError(f"{path}: decoding failed at frame {expected} of the range ({e})") from e
    raise VideoError(
        f"{path}: holds only {expected} of the {n_frames} frames expected from {start_s:.4f} s (truncated?)"
    )


def _open(path: Path) -> av.container.InputContainer:
    try:
        return av.open(str(path), "r")
    except FileNotFoundError as e:
        raise VideoError(f"{path}: file not found") from e
    except av.error.FFmpegError as e:
        raise VideoError(f"{path}: not a readable video (truncated or corrupt: {e})") from e
