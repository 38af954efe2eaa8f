"""The prompt being clicked: a task and up to two points in displayed-image pixels.

The page shows the table image at a display size of its own (``display_size = (width, height)``);
clicks arrive in those pixels ((0, 0) the top-left corner) and stay in them until a run starts,
when :meth:`PromptDraft.prompt` converts them to the policy's image size with
:meth:`upp.prompt.Prompt.resized`, the one function every resize in upp moves prompts with.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from upp.prompt import Pixel, Prompt, check_pixel, task_index
from upp.viz import draw_prompt, draw_u1

POINT_NAMES = ("u1", "u2")
ROLES: dict[str, tuple[str, str]] = {
    "displacement": ("the object to push", "the table point to push it to"),
    "grouping": ("the object to push", "the object to push it to"),
    "singulation": ("the object to isolate", "a point giving the push direction"),
}
"""What u1 and u2 mean for each task (shown on the page)."""


@dataclass
class PromptDraft:
    """Task and clicked points (display pixels) of the prompt an operator is making."""

    display_size: tuple[int, int]
    task: str = "grouping"
    points: list[Pixel] = field(default_factory=list)

    def set_task(self, task: str) -> None:
        """Choose the task (the clicked points stay: their meaning follows the task)."""
        task_index(task)
        self._check(task, self.points)
        self.task = task

    def click(self, x: float, y: float, display_size: tuple[int, int]) -> str:
        """Add the next point; returns its name. ValueError when the click lies off the image,
        was made on an image of another size, or both points are set already."""
        size = (int(display_size[0]), int(display_size[1]))
        if size != tuple(self.display_size):
            raise ValueError(
                f"the click was made on a {size[0]}x{size[1]} image but the page shows the table image "
                f"at {self.display_size[0]}x{self.display_size[1]}; reload the page"
            )
        if len(self.points) == len(POINT_NAMES):
            raise ValueError("u1 and u2 are both set: undo or clear to change them")
        name = POINT_NAMES[len(self.points)]
        try:
            point = check_pixel(name, (x, y), size)
        except ValueError as err:
            raise ValueError(f"click outside the table image: {err}") from err
        self._check(self.task, [*self.points, point])
        self.points.append(point)
        return name

    def _check(self, task: str, points: list[Pixel]) -> None:
        """Two points must make a prompt of ``task`` (singulation refuses coincident points)."""
        if len(points) == len(POINT_NAMES):
            Prompt(task, *points, tuple(self.display_size))

    def undo(self) -> None:
        """Drop the last point (nothing to undo is no error: the page may send it twice)."""
        if self.points:
            self.points.pop()

    def clear(self) -> None:
        self.points.clear()

    def prompt(self, image_size: tuple[int, int]) -> Prompt:
        """The prompt on the policy's ``image_size = (width, height)`` image; ValueError naming
        what is missing or wrong (e.g. coincident singulation points)."""
        if len(self.points) < len(POINT_NAMES):
            missing = POINT_NAMES[len(self.points) :]
            roles = ROLES[self.task]
            need = ", ".join(f"{n} ({roles[POINT_NAMES.index(n)]})" for n in missing)
            raise ValueError(f"run needs a prompt: click {need} on the table image first")
        return Prompt(self.task, *self.points, tuple(self.display_size)).resized(image_size)

    def overlay(self, image: np.ndarray) -> np.ndarray:
        """``image`` (any size) with the points drawn as :func:`upp.viz.draw_prompt` draws them."""
        if len(self.points) == len(POINT_NAMES):
            return draw_prompt(image, Prompt(self.task, *self.points, tuple(self.display_size)))
        if self.points:
            return draw_u1(image, self.points[0], self.display_size)
        return np.ascontiguousarray(image).copy()

    def as_dict(self) -> dict[str, object]:
        return {
            "task": self.task,
            "points": [list(p) for p in self.points],
            "display_size": list(self.display_size),
            "roles": ROLES[self.task],
        }
