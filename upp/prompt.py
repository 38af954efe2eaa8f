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
from dataclasses import dataclass

import numpy as np

TASKS: tuple[str, ...] = ("displacement", "grouping", "singulation")
"""The three pushing skills, in goal-vector order (after ``null``)."""

GOAL_SLOTS: tuple[str, ...] = ("null", *TASKS)
GOAL_DIM = 8
"""Length of the goal vector: 4 one-hot slots + u1 (2) + u2 or direction (2)."""


def task_index(task: str) -> int:
    """Index of ``task`` in :data:`TASKS` (0-based), with a clear error for unknown names."""
    if task not in TASKS:
        raise ValueError(f"task must be one of {list(TASKS)}, got {task!r}")
    return TASKS.index(task)


@dataclass(frozen=True)
class Prompt:
    """A visual prompt: ``task`` plus pixels ``u1``, ``u2`` (x right, y down) on an image of
    ``image_size = (width, height)`` pixels.

    displacement: u1 on the object to push, u2 the table point to push it to.
    grouping:     u1 on the source object, u2 on the target object.
    singulation:  u1 on the object to isolate, u2 a point giving the push direction.
    """

    task: str
    u1: tuple[float, float]
    u2: tuple[float, float]
    image_size: tuple[int, int]

    def __post_init__(self) -> None:
        task_index(self.task)
        w, h = self.image_size
        if not (int(w) > 0 and int(h) > 0):
            raise ValueError(f"image_size must be positive (width, height), got {self.image_size!r}")
        for name in ("u1", "u2"):
            u = getattr(self, name)
            if len(u) != 2 or not all(math.isfinite(float(c)) for c in u):
                raise ValueError(f"{name} must be two finite pixel coordinates, got {u!r}")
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
        sx = new_size[0] / self.image_size[0]
        sy = new_size[1] / self.image_size[1]
        return Prompt(
            self.task,
            (self.u1[0] * sx, self.u1[1] * sy),
            (self.u2[0] * sx, self.u2[1] * sy),
            (int(new_size[0]), int(new_size[1])),
        )

    def cropped(self, left: int, top: int, width: int, height: int) -> Prompt:
        """The same prompt on the crop ``[left, left + width) x [top, top + height)``."""
        return Prompt(
            self.task,
            (self.u1[0] - left, self.u1[1] - top),
            (self.u2[0] - left, self.u2[1] - top),
            (int(width), int(height)),
        )

    @classmethod
    def from_goal_vector(cls, g: np.ndarray, image_size: tuple[int, int]) -> Prompt:
        """Inverse of :meth:`goal_vector` for displacement and grouping; for singulation u2 is
        placed 50 px along the direction."""
        g = np.asarray(g, dtype=np.float64)
        if g.shape != (GOAL_DIM,):
            raise ValueError(f"goal vector must have shape ({GOAL_DIM},), got {g.shape}")
        slot = int(np.argmax(g[:4]))
        if slot == 0:
            raise ValueError("the null goal has no prompt")
        task = TASKS[slot - 1]
        w, h = image_size
        u1 = (g[4] * w, g[5] * h)
        u2 = (u1[0] + 50.0 * g[6], u1[1] + 50.0 * g[7]) if task == "singulation" else (g[6] * w, g[7] * h)
        return cls(task, u1, u2, (int(w), int(h)))


def null_goal() -> np.ndarray:
    """The null goal vector (one-hot ``null``, zeros elsewhere) used for CFG."""
    g = np.zeros(GOAL_DIM, dtype=np.float32)
    g[0] = 1.0
    return g
