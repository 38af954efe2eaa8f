"""Goal predicates of the paper (Sec. III-B), evaluated on the true object state.

All three report continuous errors next to the boolean, so evaluations can show how close a
failure came. An object that tipped over or left the table fails the episode whatever the task
(``failure`` names why). Thresholds come from ``GoalThresholds`` (documented defaults there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from upp.sim.config import GoalThresholds
from upp.sim.geometry import polygon_distance, rect_corners, yaw_diff_mod_pi
from upp.sim.spec import TaskSpec

ERROR_KEYS: dict[str, tuple[str, ...]] = {
    "displacement": ("distance_m",),
    "grouping": ("pair_distance_m", "angle_diff_rad"),
    "singulation": ("clearance_m", "min_gap_m"),
}
"""The continuous errors each task reports, always all of them, in this order."""


@dataclass(frozen=True)
class GoalResult:
    """``success``: the goal predicate holds and nothing failed; ``failure``: "" or the reason
    ("tipped", "off_table"); ``errors``: the task's continuous quantities (``ERROR_KEYS``)."""

    success: bool
    failure: str
    errors: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ObjectState:
    """True state of N objects: planar poses and the flags the failure checks need."""

    poses: np.ndarray  # (N, 3) [x_m, y_m, theta_rad]
    tipped: np.ndarray  # (N,) bool
    off_table: np.ndarray  # (N,) bool
    footprints_m: np.ndarray  # (N, 2) footprint length, width


def object_flags(
    xpos: np.ndarray,
    xmat: np.ndarray,
    half_size_m: np.ndarray,
    table_x_m: tuple[float, float],
    table_y_m: tuple[float, float],
    thresholds: GoalThresholds,
) -> tuple[np.ndarray, np.ndarray]:
    """(tipped (N,), off_table (N,)) from body positions (N, 3), rotations (N, 3, 3) and box half sizes (N, 3).

    Tipped: the long (local x) axis tilts more than ``tipped_tilt_rad`` from the table plane, or
    the box's lowest point is more than ``lifted_m`` above the table (it rests on something).
    A box rolled a quarter turn about its long axis still lies flat and is not tipped.
    Off table: the centre is outside the table top (plus ``table_margin_m``) or below it.
    """
    tilt = np.arcsin(np.clip(np.abs(xmat[:, 2, 0]), 0.0, 1.0))  # long axis vs. horizontal
    lowest = xpos[:, 2] - np.abs(xmat[:, 2, :] * half_size_m).sum(axis=1)
    m = thresholds.table_margin_m
    outside = (
        (xpos[:, 0] < table_x_m[0] - m)
        | (xpos[:, 0] > table_x_m[1] + m)
        | (xpos[:, 1] < table_y_m[0] - m)
        | (xpos[:, 1] > table_y_m[1] + m)
        | (xpos[:, 2] < -0.01)
    )
    tipped = ((tilt > thresholds.tipped_tilt_rad) | (lowest > thresholds.lifted_m)) & ~outside
    return tipped, outside


def displacement_errors(src_xy: np.ndarray, goal_xy: np.ndarray) -> dict[str, float]:
    return {"distance_m": float(np.linalg.norm(np.asarray(src_xy) - np.asarray(goal_xy)))}


def grouping_errors(src_pose: np.ndarray, tgt_pose: np.ndarray) -> dict[str, float]:
    return {
        "pair_distance_m": float(np.linalg.norm(src_pose[:2] - tgt_pose[:2])),
        "angle_diff_rad": float(yaw_diff_mod_pi(src_pose[2], tgt_pose[2])),
    }


def singulation_errors(src: int, poses: np.ndarray, footprints_m: np.ndarray) -> dict[str, float]:
    """Centre clearance (the paper's quantity) and footprint gap to the nearest other object."""
    others = [j for j in range(len(poses)) if j != src]
    if not others:
        return {"clearance_m": math.inf, "min_gap_m": math.inf}
    centre = min(float(np.linalg.norm(poses[src, :2] - poses[j, :2])) for j in others)
    src_rect = rect_corners(*poses[src], *footprints_m[src])
    gap = min(polygon_distance(src_rect, rect_corners(*poses[j], *footprints_m[j])) for j in others)
    return {"clearance_m": centre, "min_gap_m": gap}


def evaluate_goal(task: TaskSpec, state: ObjectState, thresholds: GoalThresholds) -> GoalResult:
    """The goal predicate of ``task`` on ``state``, with continuous errors and failure checks.

    displacement: |p_src - goal| < displacement_eps_m
    grouping:     |p_src - p_tgt| < grouping_eps_m and |theta_src - theta_tgt| (mod pi) < grouping_delta_rad
    singulation:  |p_src - p_j| > singulation_r_m for every other object j
    """
    poses = np.asarray(state.poses, dtype=np.float64)
    task.check_objects(len(poses))
    src = task.source_index
    if task.task == "displacement":
        errors = displacement_errors(poses[src, :2], np.asarray(task.goal_xy_m))
        holds = errors["distance_m"] < thresholds.displacement_eps_m
    elif task.task == "grouping":
        errors = grouping_errors(poses[src], poses[task.target_index])
        holds = (
            errors["pair_distance_m"] < thresholds.grouping_eps_m
            and errors["angle_diff_rad"] < thresholds.grouping_delta_rad
        )
    else:
        errors = singulation_errors(src, poses, np.asarray(state.footprints_m))
        holds = errors["clearance_m"] > thresholds.singulation_r_m
    failure = "off_table" if np.any(state.off_table) else "tipped" if np.any(state.tipped) else ""
    return GoalResult(success=bool(holds) and not failure, failure=failure, errors=errors)


def poses_from_bodies(xpos: np.ndarray, xquat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Planar poses (N, 3) and rotation matrices (N, 3, 3) from body positions and quaternions."""
    mats = np.empty((len(xquat), 9))
    for i, q in enumerate(xquat):
        mujoco.mju_quat2Mat(mats[i], q)
    mats = mats.reshape(-1, 3, 3)
    theta = np.arctan2(mats[:, 1, 0], mats[:, 0, 0])
    return np.column_stack([xpos[:, 0], xpos[:, 1], theta]), mats
