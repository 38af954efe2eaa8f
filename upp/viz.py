"""Image overlays (prompt, finger paths) and an atomic mp4 episode writer.

Colours follow the paper's figures: u1 blue, u2 green (an arrow from u1 to u2 for singulation,
whose u2 only gives a direction); the right finger's path in warm colours, the left finger's in
cold ones, brightening with time. Images are RGB uint8 (H, W, 3); pixels are continuous
(``upp.sim``), so a prompt clicked on a W x H image is scaled onto any other image size.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path
from types import TracebackType

import av
import cv2
import numpy as np

from upp.prompt import Prompt, check_pixel, resize_pixel

U1_RGB = (30, 90, 255)
U2_RGB = (40, 200, 60)
LEFT_PATH_RGB = ((40, 60, 160), (80, 220, 255))  # cold: dark blue -> cyan
RIGHT_PATH_RGB = ((170, 30, 20), (255, 220, 40))  # warm: dark red -> yellow
_SUBPIXEL_BITS = 4  # cv2 fixed-point drawing: 1/16 px precision for continuous coordinates


def _check_image(image: np.ndarray) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"image must be (H, W, 3) uint8, got shape {img.shape} dtype {img.dtype}")
    return np.ascontiguousarray(img).copy()


def _fixed(points: np.ndarray) -> np.ndarray:
    """Continuous pixel coordinates -> cv2 fixed-point integer coordinates (pixel centres at i + 0.5)."""
    return np.round((np.asarray(points, dtype=np.float64) - 0.5) * (1 << _SUBPIXEL_BITS)).astype(np.int32)


def _scale(image: np.ndarray) -> float:
    return max(1.0, image.shape[0] / 240.0)


def draw_prompt(image: np.ndarray, prompt: Prompt) -> np.ndarray:
    """A copy of ``image`` with the prompt drawn: u1 a blue dot, u2 a green dot (displacement,
    grouping) or a green arrow from u1 through u2 (singulation). The prompt is scaled from its
    ``image_size`` to this image's size."""
    img = _check_image(image)
    h, w = img.shape[:2]
    p = prompt if tuple(prompt.image_size) == (w, h) else prompt.resized((w, h))
    s = _scale(img)
    u1, u2 = _fixed(p.u1), _fixed(p.u2)
    if p.task == "singulation":
        cv2.arrowedLine(
            img, tuple(u1), tuple(u2), U2_RGB, round(2 * s), cv2.LINE_AA, _SUBPIXEL_BITS, tipLength=0.25
        )
    else:
        _dot(img, u2, U2_RGB)
    _dot(img, u1, U1_RGB)
    return img


def draw_u1(image: np.ndarray, u1: tuple[float, float], image_size: tuple[int, int]) -> np.ndarray:
    """A copy of ``image`` with only u1 drawn, exactly as :func:`draw_prompt` draws it (a prompt
    whose second point is not clicked yet). ``u1`` is a pixel of an ``image_size = (width,
    height)`` image, scaled to this image's size as prompts are."""
    img = _check_image(image)
    h, w = img.shape[:2]
    _dot(img, _fixed(resize_pixel(check_pixel("u1", u1, image_size), image_size, (w, h))), U1_RGB)
    return img


def _dot(img: np.ndarray, centre: np.ndarray, rgb: tuple[int, int, int]) -> None:
    """A prompt point in place: a filled ``rgb`` disc with a white rim at cv2 fixed-point ``centre``."""
    s = _scale(img)
    radius = round(4 * s * (1 << _SUBPIXEL_BITS))
    cv2.circle(img, tuple(centre), radius, (255, 255, 255), round(2 * s) + 1, cv2.LINE_AA, _SUBPIXEL_BITS)
    cv2.circle(img, tuple(centre), radius, rgb, -1, cv2.LINE_AA, _SUBPIXEL_BITS)


def draw_path(
    image: np.ndarray,
    points_px: np.ndarray,
    colors: tuple[tuple[int, int, int], tuple[int, int, int]] = LEFT_PATH_RGB,
    thickness_px: int = 2,
) -> np.ndarray:
    """A copy of ``image`` with the polyline ``points_px`` (T, 2), its colour ramping from
    ``colors[0]`` (first point) to ``colors[1]`` (last point)."""
    img = _check_image(image)
    pts = np.asarray(points_px, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or not np.all(np.isfinite(pts)):
        raise ValueError(f"points_px must be finite with shape (T, 2), got {pts.shape}")
    if len(pts) < 2:
        return img
    c0, c1 = np.array(colors[0], dtype=np.float64), np.array(colors[1], dtype=np.float64)
    fixed = _fixed(pts)
    t = round(thickness_px * _scale(img))
    for k in range(len(pts) - 1):
        c = c0 + (c1 - c0) * (k / max(1, len(pts) - 2))
        cv2.line(
            img,
            tuple(fixed[k]),
            tuple(fixed[k + 1]),
            tuple(int(v) for v in c),
            t,
            cv2.LINE_AA,
            _SUBPIXEL_BITS,
        )
    return img


def draw_finger_paths(image: np.ndarray, left_px: np.ndarray, right_px: np.ndarray) -> np.ndarray:
    """A copy of ``image`` with the left finger's path (cold colours) and the right finger's (warm)."""
    return draw_path(draw_path(image, left_px, LEFT_PATH_RGB), right_px, RIGHT_PATH_RGB)


def compose_frame(
    table: np.ndarray,
    wrist: np.ndarray | None = None,
    prompt: Prompt | None = None,
    finger_paths_px: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """One video frame: the table image with the prompt and finger paths (left, right) drawn,
    and the wrist image beside it when given. (H, W or 2W, 3) uint8."""
    img = _check_image(table)
    if finger_paths_px is not None:
        img = draw_finger_paths(img, *finger_paths_px)
    if prompt is not None:
        img = draw_prompt(img, prompt)
    if wrist is None:
        return img
    w = _check_image(wrist)
    if w.shape[0] != img.shape[0]:
        w = cv2.resize(
            w, (round(w.shape[1] * img.shape[0] / w.shape[0]), img.shape[0]), interpolation=cv2.INTER_AREA
        )
    return np.concatenate([img, w], axis=1)


class EpisodeVideoWriter:
    """Writes RGB frames to an H.264 (yuv420p) mp4 with PyAV, atomically.

    Frames go to ``<path>.tmp``; ``close()`` renames it to ``path`` only after the encoder is
    flushed, so an interrupted run never leaves a truncated ``path``. Used as a context manager,
    an exception discards the partial file. Frame i has timestamp i / fps.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float = 10.0, crf: int = 23) -> None:
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.path = Path(path)
        self.tmp_path = self.path.with_name(self.path.name + ".tmp")
        self.fps = Fraction(fps).limit_denominator(1000)
        self.crf = int(crf)
        self._container: av.container.OutputContainer | None = None
        self._stream = None
        self._size: tuple[int, int] | None = None
        self.n_frames = 0

    def add(self, frame: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 RGB frame; H and W must be even (yuv420p) and constant."""
        img = _check_image(frame)
        h, w = img.shape[:2]
        if h % 2 or w % 2:
            raise ValueError(f"yuv420p needs even frame sizes, got {w}x{h}")
        if self._container is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._container = av.open(str(self.tmp_path), mode="w", format="mp4")
            self._stream = self._container.add_stream("libx264", rate=self.fps)
            self._stream.width, self._stream.height = w, h
            self._stream.pix_fmt = "yuv420p"
            self._stream.options = {"crf": str(self.crf), "preset": "veryfast"}
            self._size = (w, h)
        elif (w, h) != self._size:
            raise ValueError(f"frame size changed from {self._size} to {(w, h)}")
        vf = av.VideoFrame.from_ndarray(img, format="rgb24")
        vf.pts = self.n_frames
        for packet in self._stream.encode(vf):
            self._container.mux(packet)
        self.n_frames += 1

    def close(self) -> Path:
        """Flush, close and move the file into place; returns ``path``."""
        if self._container is None:
            raise ValueError(f"no frames were written to {self.path}")
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()
        self._container = None
        os.replace(self.tmp_path, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file."""
        if self._container is not None:
            self._container.close()
            self._container = None
        self.tmp_path.unlink(missing_ok=True)

    def __enter__(self) -> EpisodeVideoWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_video(path: str | os.PathLike[str], frames: Iterable[np.ndarray], fps: float = 10.0) -> Path:
    """Write ``frames`` (RGB uint8) to an H.264 mp4 at ``path``, atomically."""
    with EpisodeVideoWriter(path, fps) as writer:
        for frame in frames:
            writer.add(frame)
    return writer.path
