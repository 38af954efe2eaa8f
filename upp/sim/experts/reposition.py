"""Repositioning push: free the face the transport needs when the EE cannot reach it.

In transport the grouping expert pushes the block along one of its own axes, its yaw held, and
so only through the face opposite that axis. Near the workspace edge that face may lie where the
EE cannot get (the block's end towards the edge, say, when it must come away from the edge): the
push machine then takes a face far off the axis, and the block, its yaw held, slides along that
face's normal, often further towards the edge, until no face brings it back. An operator first
pushes the block a little, on a face the EE does reach, to where the wanted face comes within
reach, then carries on. :func:`plan_reposition` finds such a short push: along another of the
block's axes (its yaw held), its sweep clear of the other blocks, the shortest one (then the one
nearest the wanted direction) after which the wanted face is reachable.

Where the block's long axis points at the edge and it must come away from it along that axis,
no push along its other axes helps (it only slides along the edge, its end still out of reach).
An operator then turns the block first, its long side to the edge, brings it away broadside and
turns it back once its ends are within reach: :func:`detour_yaw` is the yaw of that turn.

The planners are pure geometry: the expert passes in what the EE can reach and what the block may
sweep, so they can be tested on built scenes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from upp.sim.experts.config import RepositionConfig
from upp.sim.experts.planner import Workspace
from upp.sim.geometry import Box


def axis_directions(box: Box) -> list[np.ndarray]:
    """The block's four axis directions (2,) in the transport's order: +x, +y, -x, -y (block frame)."""
    long_axis, short_axis = box.axes
    return [long_axis, short_axis, -long_axis, -short_axis]


def pushing_face(axis: int) -> int:
    """The face (see :mod:`upp.sim.experts.contact`) pushed to move a block along ``axis`` (an
    index into :func:`axis_directions`): the one whose outward normal points the other way."""
    if axis not in (0, 1, 2, 3):
        raise ValueError(f"axis must be 0..3, got {axis!r}")
    return (axis + 2) % 4


@dataclass(frozen=True)
class Reposition:
    """Push the block ``distance_m`` along the unit ``direction`` (2,) (its ``axis``), its yaw
    held, to bring the face that pushes it along ``freed_axis`` within reach."""

    axis: int
    direction: np.ndarray
    distance_m: float
    freed_axis: int


def plan_reposition(
    box: Box,
    wanted_axis: int,
    reachable: Callable[[Box, int], bool],
    sweep_clear: Callable[[Box], bool],
    preferred: np.ndarray,
    cfg: RepositionConfig,
) -> Reposition | None:
    """The shortest push of ``box`` along one of its other axes (yaw held) after which the face
    that moves it along ``wanted_axis`` is reachable; among equally short ones, the one whose
    direction is nearest ``preferred`` (unit (2,), e.g. the block's route). ``reachable(box,
    face)`` says whether the EE can push ``face`` of a block at that pose, ``sweep_clear(box)``
    whether the block may stand there (checked at ``cfg.sweep_samples`` poses along the push);
    the lengths ``cfg.steps_m`` are tried; None when no tried push frees the face."""
    if not np.all(np.isfinite(preferred)) or abs(float(np.linalg.norm(preferred)) - 1.0) > 1e-6:
        raise ValueError(f"preferred must be a unit (2,) vector, got {np.asarray(preferred).tolist()}")
    face = pushing_face(wanted_axis)
    directions = axis_directions(box)
    candidates = [
        k for k in range(4) if k != wanted_axis and reachable(box, pushing_face(k))
    ]  # (the wanted one is unreachable, else there is nothing to free)
    candidates.sort(key=lambda k: -float(directions[k] @ preferred))
    samples = cfg.sweep_samples
    for distance in cfg.steps_m:
        for k in candidates:
            d = directions[k]
            poses = [box.center + d * s for s in np.linspace(distance / samples, distance, samples)]
            moved = [box.moved(p[0], p[1], box.theta) for p in poses]
            if all(sweep_clear(b) for b in moved) and reachable(moved[-1], face):
                return Reposition(k, d, distance, wanted_axis)
    return None


def detour_yaw(box: Box, end_normal: np.ndarray, workspace: Workspace, reach_m: float) -> float:
    """The yaw (rad) that turns ``box`` with its long side to the workspace edge beyond its end
    whose outward normal is ``end_normal`` (unit (2,)): the edge that the point ``reach_m``
    beyond that end crosses (x: the block turned along y, yaw pi/2; y: along x, yaw 0); at a
    corner, or with the point inside, a quarter turn from the block's yaw."""
    if not math.isfinite(reach_m) or reach_m < 0.0:
        raise ValueError(f"reach_m must be a finite distance >= 0 m, got {reach_m!r}")
    p = box.center + np.asarray(end_normal, dtype=float) * (box.half_length_m + reach_m)
    past_x = not workspace.x_min <= p[0] <= workspace.x_max
    past_y = not workspace.y_min <= p[1] <= workspace.y_max
    if past_x != past_y:
        return 0.5 * math.pi if past_x else 0.0
    return box.theta + 0.5 * math.pi
