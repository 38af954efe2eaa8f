"""Video frames of a cleaning episode: the table image with the plan, its object points, the
current Group prompt (u1 blue, u2 green, as ``upp.viz``) or Grasp candidate drawn."""

from __future__ import annotations

import math

import cv2
import numpy as np

from upp.clean.graspability import GraspCandidate
from upp.clean.plan import Plan
from upp.prompt import Prompt
from upp.viz import draw_prompt

TEXT_RGB = (255, 255, 255)
POINT_RGB = (255, 200, 0)
GRASP_RGB = (255, 60, 200)
SCALE = 2
"""Frames are drawn at twice the camera's size, so that the text stays legible."""


def _text(img: np.ndarray, text: str, row: int) -> None:
    y = 14 + 16 * row
    cv2.putText(img, text, (4, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 2, cv2.LINE_AA)
    cv2.putText(img, text, (4, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, TEXT_RGB, 1, cv2.LINE_AA)


def cleaning_frame(
    image: np.ndarray,
    plan: Plan | None,
    status: str,
    prompt: Prompt | None = None,
    grasp_px: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """(2H, 2W, 3) uint8: ``image`` enlarged, the plan's points and steps, a status line, the
    Group prompt or the Grasp's jaw line (pixel ends of the opening) when given."""
    h, w = image.shape[:2]
    img = cv2.resize(np.ascontiguousarray(image), (w * SCALE, h * SCALE), interpolation=cv2.INTER_NEAREST)
    if plan is not None:
        for o in plan.objects:
            p = (round(o.point_px[0] * SCALE), round(o.point_px[1] * SCALE))
            cv2.drawMarker(img, p, POINT_RGB, cv2.MARKER_TILTED_CROSS, 10, 2, cv2.LINE_AA)
            cv2.putText(
                img, str(o.id), (p[0] + 6, p[1] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, POINT_RGB, 1, cv2.LINE_AA
            )
        _text(img, f"plan ({plan.source}): {plan.describe()}", 0)
    _text(img, status, 1)
    if prompt is not None:
        img = draw_prompt(img, prompt)
    if grasp_px is not None:
        a, b = (tuple(round(v * SCALE) for v in p) for p in grasp_px)
        cv2.line(img, a, b, GRASP_RGB, 2, cv2.LINE_AA)
        for p in (a, b):
            cv2.circle(img, p, 4, GRASP_RGB, -1, cv2.LINE_AA)
    return img


def jaw_line_px(cand: GraspCandidate, camera, z_m: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of the two ends of a candidate's opening, at height ``z_m``."""
    d = 0.5 * cand.opening_m * np.array([math.cos(cand.angle_rad), math.sin(cand.angle_rad), 0.0])
    c = np.array([cand.x_m, cand.y_m, z_m])
    return camera.project(c - d), camera.project(c + d)
