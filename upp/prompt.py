"""Visual prompts: a task specifier plus two pixels clicked on the table-camera image.

The goal vector (length 8, the network's view of a prompt) is fixed in docs/conventions.md (Goal vector):

    [onehot(null, displacement, grouping, singulation) | u1 / (W, H) | second]

where ``second`` is u2 / (W, H) for displacement and grouping, and the unit push direction
(u2 - u1) / |u2 - u1| (in pixel space) for singulation. The null goal is one-hot ``null`` and
zeros elsewhere. Pixels always refer to the table image the prompt was clicked on, whose size is
recorded with the prompt; crops and resizes move the prompt with the image (see ``Prompt.resized``
and ``Prompt.cropped``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any

import numpy as np

TASKS: tuple[str, ...] = ("displacement", "grouping", "singulation")
"""The three pushing skills, in goal-vector order (after ``null``)."""

GOAL_SLOTS: tuple[str, ...] = ("null", *TASKS)
GOAL_DIM = 8
"""Length of the goal vector: 4 one-hot slots + u1 (2) + u2 or direction (2)."""
MAX_IMAGE_SIDE_PX = 1 << 16
"""Largest image side a prompt may refer to (a guard against garbage sizes, not a camera limit)."""
Pixel = tuple[float, float]
"""Continuous (x, y) image coordinates: x right, y down, (0, 0) the image's top-left corner."""
SINGULATION_U2_PX = 50.0
"""Length (px) of the segment u1 -> u2 that :meth:`Prompt.from_goal_vector` draws for singulation."""


def task_index(task: str) -> int:
    """Index of ``task`` in :data:`TASKS` (0-based), with a clear error for unknown names."""
    if not isinstance(task, str) or task not in TASKS:
        raise ValueError(f"task must be one of {list(TASKS)}, got {task!r}")
    return TASKS.index(task)


def _pair(name: str, value: Any, kind: type, what: str) -> tuple[Any, Any]:
    """``value`` as a pair of ``kind`` numbers (bools excluded), or a ValueError naming ``name``."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    pair = tuple(value)
    if len(pair) != 2 or not all(isinstance(v, kind) and not isinstance(v, bool | np.bool_) for v in pair):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return pair


def _image_size(value: Any) -> tuple[int, int]:
    """``value`` as (width, height) ints in [1, MAX_IMAGE_SIDE_PX]."""
    w, h = (int(v) for v in _pair("image_size", value, Integral, "two integers (width, height) in pixels"))
    if not (0 < w <= MAX_IMAGE_SIDE_PX and 0 < h <= MAX_IMAGE_SIDE_PX):
        raise ValueError(
            f"image_size must be positive (width, height) of at most {MAX_IMAGE_SIDE_PX} px, got {value!r}"
        )
    return w, h


def _pixel(name: str, value: Any, size: tuple[int, int]) -> Pixel:
    """``value`` as a finite (x, y) in ``[0, W] x [0, H]`` of an image of ``size``."""
    pair = _pair(name, value, Real, "two pixel coordinates (x, y)")
    try:
        x, y = float(pair[0]), float(pair[1])
    except OverflowError:  # an int too large for a float
        x = y = math.inf
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{name} must be two finite pixel coordinates, got {value!r}")
    w, h = size
    if not (0.0 <= x <= w and 0.0 <= y <= h):
        raise ValueError(
            f"{name}={(x, y)} lies outside the {w}x{h} image: pixels must be in [0, {w}] x [0, {h}] "
            "(x right, y down from the top-left corner)"
        )
    return x, y


def check_pixel(name: str, value: Any, image_size: tuple[int, int]) -> Pixel:
    """``value`` as a finite pixel (x, y) in ``[0, W] x [0, H]`` of an image of ``image_size =
    (width, height)``, checked as a prompt checks u1 and u2 (ValueError naming ``name`` otherwise)."""
    return _pixel(name, value, _image_size(image_size))


def resize_pixel(u: Pixel, from_size: tuple[int, int], to_size: tuple[int, int]) -> Pixel:
    """Pixel ``u`` of a ``from_size = (width, height)`` image on that image resized to ``to_size``:
    each axis scaled by the ratio of the sizes ((0, 0) stays the top-left corner), clamped against
    rounding only. What :meth:`Prompt.resized` does to u1 and u2."""
    fw, fh = _image_size(from_size)
    w, h = _image_size(to_size)
    sx, sy = w / fw, h / fh
    return (min(float(u[0]) * sx, w), min(float(u[1]) * sy, h))


def _shortened(u1: Pixel, u2: Pixel, size: tuple[int, int]) -> Pixel:
    """u2 moved towards u1 (in the image) along their segment until it lies in the image too."""
    dx, dy = u2[0] - u1[0], u2[1] - u1[1]
    n = math.hypot(dx, dy)
    if not (math.isfinite(n) and n > 0):
        return u2  # the constructor names the problem
    t = n
    for c, d, side in ((u1[0], dx / n, size[0]), (u1[1], dy / n, size[1])):
        if d > 0:
            t = min(t, (side - c) / d)
        elif d < 0:
            t = min(t, -c / d)
    t = max(t, 0.0)
    # Clamped against rounding: a change of ~1e-13 px, which leaves the direction as it was.
    return (min(max(u1[0] + t * dx / n, 0.0), size[0]), min(max(u1[1] + t * dy / n, 0.0), size[1]))


@dataclass(frozen=True)
class Prompt:
    """A visual prompt: ``task`` plus pixels ``u1``, ``u2`` (x right, y down) on an image of
    ``image_size = (width, height)`` pixels.

    displacement: u1 on the object to push, u2 the table point to push it to.
    grouping:     u1 on the source object, u2 on the target object.
    singulation:  u1 on the object to isolate, u2 a point giving the push direction.

    Both pixels lie on the image: ``[0, W] x [0, H]`` (continuous coordinates, (0, 0) the top-left
    corner of the top-left pixel); construction stores them as float tuples and the size as ints,
    and raises ValueError naming the field otherwise.
    """

    task: str
    u1: tuple[float, float]
    u2: tuple[float, float]
    image_size: tuple[int, int]

    def __post_init__(self) -> None:
        task_index(self.task)
        size = _image_size(self.image_size)
        object.__setattr__(self, "image_size", size)
        for name in ("u1", "u2"):
            object.__setattr__(self, name, _pixel(name, getattr(self, name), size))
        if self.task == "singulation" and self._direction_norm() < 1e-6:
            raise ValueError(
                f"singulation prompt needs distinct points to define a direction, got u1={self.u1} u2={self.u2}"
            )

    def _direction_norm(self) -> float:
        return math.hypot(float(self.u2[0]) - float(self.u1[0]), float(self.u2[1]) - float(self.u1[1]))

    def goal_vector(self) -> np.ndarray:
        """The 8-D goal vector of docs/conventions.md, Goal vector (float32)."""
        w, h = (float(s) for s in self.image_size)
        g = np.zeros(GOAL_DIM, dtype=np.float32)
        g[1 + task_index(self.task)] = 1.0
        g[4:6] = (self.u1[0] / w, self.u1[1] / h)
        if self.task == "singulation":
            n = self._direction_norm()
            g[6:8] = ((self.u2[0] - self.u1[0]) / n, (self.u2[1] - self.u1[1]) / n)
        else:
            g[6:8] = (self.u2[0] / w, self.u2[1] / h)
        return g

    def resized(self, new_size: tuple[int, int]) -> Prompt:
        """The same prompt on the image resized to ``new_size = (width, height)``."""
        size = _image_size(new_size)
        u1, u2 = (resize_pixel(u, self.image_size, size) for u in (self.u1, self.u2))
        return Prompt(self.task, u1, u2, size)

    def cropped(self, left: int, top: int, width: int, height: int) -> Prompt:
        """The same prompt on the crop ``[left, left + width) x [top, top + height)``.

        A crop that cuts u1 off (or u2 of displacement and grouping) leaves no prompt: ValueError
        naming the crop. A singulation u2 off the crop is moved towards u1 onto the crop's border
        (its direction, all the goal vector keeps of it, is unchanged).
        """
        size = _image_size((width, height))
        u1 = (self.u1[0] - left, self.u1[1] - top)
        u2 = (self.u2[0] - left, self.u2[1] - top)
        if self.task == "singulation" and 0 <= u1[0] <= size[0] and 0 <= u1[1] <= size[1]:
            u2 = _shortened(u1, u2, size)
        try:
            return Prompt(self.task, u1, u2, size)
        except ValueError as err:
            raise ValueError(
                f"the crop [{left}, {left + size[0]}) x [{top}, {top + size[1]}) of the "
                f"{self.image_size[0]}x{self.image_size[1]} image cuts the prompt off: {err}"
            ) from err

    @classmethod
    def from_goal_vector(cls, g: np.ndarray, image_size: tuple[int, int]) -> Prompt:
        """Inverse of :meth:`goal_vector` for displacement and grouping; for singulation u2 is
        placed ``SINGULATION_U2_PX`` along the direction, nearer u1 where the image ends first."""
        g = np.asarray(g, dtype=np.float64)
        if g.shape != (GOAL_DIM,):
            raise ValueError(f"goal vector must have shape ({GOAL_DIM},), got {g.shape}")
        slot = int(np.argmax(g[:4]))
        if slot == 0:
            raise ValueError("the null goal has no prompt")
        task = TASKS[slot - 1]
        size = _image_size(image_size)
        w, h = size
        u1 = _pixel("u1", (float(g[4] * w), float(g[5] * h)), size)
        if task == "singulation":
            u2 = _shortened(u1, (u1[0] + SINGULATION_U2_PX * g[6], u1[1] + SINGULATION_U2_PX * g[7]), size)
        else:
            u2 = (float(g[6] * w), float(g[7] * h))
        return cls(task, u1, u2, size)


def null_goal() -> np.ndarray:
    """The null goal vector (one-hot ``null``, zeros elsewhere) used for CFG."""
    g = np.zeros(GOAL_DIM, dtype=np.float32)
    g[0] = 1.0
    return g
