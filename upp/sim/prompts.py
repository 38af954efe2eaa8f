"""Prompt samplers (true-state task -> pixels on I0) and prompt resolution (pixels -> task).

Sampling stands in for the operator (``"human"``: near the object's visible centroid, small
noise) or a VLM planner (``"vlm"``: any visible pixel of the object, edges and corners included,
as the paper observed). Resolution is the paper's reading of a prompt with the oracles, and is
what success is judged on.
"""

from __future__ import annotations

import numpy as np

from upp.camera import PinholeCamera
from upp.prompt import Prompt
from upp.sim.config import PromptSamplerConfig
from upp.sim.oracles import obj_oracle, pos_oracle
from upp.sim.spec import TaskSpec

_MAX_TRIES = 32
_MIN_SINGULATION_LENGTH_M = 0.02


def _check_image(prompt_size: tuple[int, int], segmentation: np.ndarray) -> None:
    h, w = segmentation.shape
    if tuple(prompt_size) != (w, h):
        raise ValueError(
            f"prompt image_size {tuple(prompt_size)} does not match the table image ({w}, {h}); "
            "move the prompt with Prompt.resized first"
        )


class PromptSampler:
    """Samples prompts from a ``TaskSpec`` and the segmentation of I0 (see ``PromptSamplerConfig``).

    Every pixel it returns lies on the image: a human click on an object is redrawn until it lands
    on the object (then the object's pixel nearest its centroid), a VLM click is on the object by
    construction, a displacement goal click is clipped to the image (``table_pixel``) and a
    singulation direction click is moved nearer u1 until it lands on the image.
    """

    def __init__(self, cfg: PromptSamplerConfig | None = None) -> None:
        self.cfg = cfg or PromptSamplerConfig()

    def object_pixel(
        self, segmentation: np.ndarray, index: int, rng: np.random.Generator
    ) -> tuple[float, float]:
        """A click on object ``index``: near its visible centroid (human) or anywhere on it (vlm)."""
        rows, cols = np.nonzero(segmentation == index)
        if len(rows) < self.cfg.min_visible_px:
            raise ValueError(
                f"object {index} shows {len(rows)} pixels in the table image, fewer than "
                f"min_visible_px={self.cfg.min_visible_px}: it cannot be prompted"
            )
        if self.cfg.kind == "vlm":
            k = int(rng.integers(len(rows)))
            return (float(cols[k] + rng.random()), float(rows[k] + rng.random()))
        centre = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
        h, w = segmentation.shape
        for _ in range(_MAX_TRIES):
            u = centre + rng.normal(0.0, self.cfg.noise_px, size=2)
            col, row = int(np.floor(u[0])), int(np.floor(u[1]))
            if 0 <= col < w and 0 <= row < h and segmentation[row, col] == index:
                return (float(u[0]), float(u[1]))
        # The visible region is not convex around its centroid (occlusion): click the nearest pixel.
        k = int(np.argmin((cols + 0.5 - centre[0]) ** 2 + (rows + 0.5 - centre[1]) ** 2))
        return (float(cols[k] + 0.5), float(rows[k] + 0.5))

    def table_pixel(
        self, camera: PinholeCamera, xy_m: np.ndarray, rng: np.random.Generator, clip: bool = True
    ) -> tuple[float, float]:
        """A click on the table point ``xy_m``: its projection plus Gaussian noise of ``noise_px``.

        A click the noise carries off the image is clipped back onto its border (the noise models
        the operator's aim, not a click beside the image); with ``clip=False``, or when the
        projection is off the image too, it is a ValueError.
        """
        projection = camera.project(np.array([xy_m[0], xy_m[1], 0.0]))
        u = projection + rng.normal(0.0, self.cfg.noise_px, size=2)
        if not camera.in_image(u):
            if not (clip and camera.in_image(projection)):
                raise ValueError(
                    f"table point {np.round(xy_m, 4).tolist()} is outside the table camera's image"
                )
            u = np.clip(u, 0.0, camera.image_size)
        return (float(u[0]), float(u[1]))

    def sample(
        self, task: TaskSpec, segmentation: np.ndarray, camera: PinholeCamera, rng: np.random.Generator
    ) -> Prompt:
        """The prompt (pixels on I0 of size ``camera.image_size``) that asks for ``task``."""
        u1 = self.object_pixel(segmentation, task.source_index, rng)
        if task.task == "displacement":
            u2 = self.table_pixel(camera, np.asarray(task.goal_xy_m), rng)
        elif task.task == "grouping":
            u2 = self.object_pixel(segmentation, task.target_index, rng)
        else:
            u2 = self._direction_pixel(camera, u1, np.asarray(task.direction_xy), rng)
        return Prompt(task.task, u1, u2, camera.image_size)

    def _direction_pixel(
        self, camera: PinholeCamera, u1: tuple[float, float], direction: np.ndarray, rng: np.random.Generator
    ) -> tuple[float, float]:
        """u2 such that Pos(u2) - Pos(u1) points along ``direction``, shortened to stay in the image
        (not clipped: clipping would turn the direction)."""
        start = pos_oracle(camera, u1)
        length = self.cfg.singulation_length_m
        while length >= _MIN_SINGULATION_LENGTH_M:
            try:
                return self.table_pixel(camera, start + length * direction, rng, clip=False)
            except ValueError:
                length /= 2.0
        raise ValueError(
            f"no push direction pixel for direction {direction.tolist()} from {u1} inside the image"
        )


def _table_point(camera: PinholeCamera, prompt: Prompt, name: str) -> np.ndarray:
    """``Pos(I0, u)`` of the prompt's pixel ``name``, with an error naming it when its ray misses the table."""
    u = getattr(prompt, name)
    try:
        return pos_oracle(camera, u)
    except ValueError as err:
        raise ValueError(f"prompt {name}={u} shows no table point: {err}") from err


def resolve_prompt(prompt: Prompt, segmentation: np.ndarray, camera: PinholeCamera) -> TaskSpec:
    """The task a prompt asks for, read with the oracles on I0 (paper, Sec. III-B/C).

    source = Obj(I0, u1); displacement goal = Pos(I0, u2); grouping target = Obj(I0, u2);
    singulation direction = unit(Pos(I0, u2) - Pos(I0, u1)). Raises ValueError when u1 (or the
    grouping u2) shows no object, or grouping names the same object twice.
    """
    seg = np.asarray(segmentation)
    _check_image(prompt.image_size, seg)
    src = obj_oracle(seg, prompt.u1)
    if src is None:
        raise ValueError(f"prompt u1={prompt.u1} shows no object in the initial table image")
    if prompt.task == "displacement":
        return TaskSpec("displacement", src, goal_xy_m=tuple(_table_point(camera, prompt, "u2")))
    if prompt.task == "grouping":
        tgt = obj_oracle(seg, prompt.u2)
        if tgt is None or tgt == src:
            raise ValueError(
                f"grouping prompt u2={prompt.u2} must show an object other than the source {src}, got {tgt}"
            )
        return TaskSpec("grouping", src, target_index=tgt)
    d = _table_point(camera, prompt, "u2") - _table_point(camera, prompt, "u1")
    return TaskSpec("singulation", src, direction_xy=tuple(d))
