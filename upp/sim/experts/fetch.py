"""Fetching the target: the grouping expert's last push when the source's own push cannot finish.

The grouping predicate asks only that the two blocks' centres lie within ``grouping_eps_m`` and
their yaws agree (mod pi); it does not ask which block moved. A source lying beside the target,
aligned with it but offset along it, sometimes cannot close that offset itself: the face that
pushes it along the target is beyond the EE's reach at the workspace edge, or every press drags the
target along with it. An operator then pushes the *target* along its own long axis, end-on, until
the two are level. :func:`fetch_push` says whether a pair qualifies and how the target would be
pushed; the expert checks what the EE can reach and what the target may sweep (it passes them in,
so the rule is pure geometry and can be tested on built pairs).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from upp.sim.experts.config import FetchConfig
from upp.sim.geometry import Box, angle_diff_mod_pi


def pair_offsets(target: Box, source: Box) -> tuple[float, float]:
    """The source's centre in the target's frame (m): along the target's long axis, and across it."""
    rel = source.center - target.center
    return float(rel @ target.axes[0]), float(rel @ target.axes[1])


@dataclass(frozen=True)
class Fetch:
    """Push the target ``distance_m`` along the unit ``direction`` (2,) (towards the source: level
    with it, beside it), mainly through ``face`` (see :mod:`upp.sim.experts.contact`: its end away
    from the source, or the long side away from it when the move is mostly across), turning it by
    ``turn_rad`` onto the source's yaw on the way."""

    direction: np.ndarray
    distance_m: float
    face: int
    turn_rad: float


def fetch_push(
    target: Box,
    source: Box,
    gap_m: float,
    cfg: FetchConfig,
    reachable: Callable[[Box, int], bool] | None = None,
    sweep_clear: Callable[[Box], bool] | None = None,
    samples: int = 4,
) -> Fetch | None:
    """How to push ``target`` to the source's side (level with it, ``gap_m`` between their long
    sides), or None where the pair does not qualify: the source more than ``cfg.across_m`` across
    the target's long axis or ``cfg.along_max_m`` along it, the move shorter than ``cfg.done_m``,
    or the yaws (mod pi) more than ``cfg.yaw_rad`` apart; with ``reachable(box, face)``, also where
    the EE cannot push the face the move needs; with ``sweep_clear(box)``, where the target's
    travel (``samples`` poses) would hit another block. A source closer across than side by side
    is not pushed apart: the target only moves along."""
    along, across = pair_offsets(target, source)
    turn = angle_diff_mod_pi(source.theta, target.theta)
    if abs(across) > cfg.across_m or abs(along) > cfg.along_max_m or abs(turn) > cfg.yaw_rad:
        return None
    beside_m = target.half_width_m + source.half_width_m + gap_m
    closer = math.copysign(max(abs(across) - beside_m, 0.0), across)
    move = target.axes[0] * along + target.axes[1] * closer
    distance = float(np.linalg.norm(move))
    if distance <= cfg.done_m:
        return None
    direction = move / distance
    # The end whose outward normal points away from the source, or, for a move mostly across, the
    # long side away from it.
    end, side = (2 if along > 0 else 0), (3 if across > 0 else 1)
    face = end if abs(along) >= abs(closer) else side
    if reachable is not None and not reachable(target, face):
        return None
    if sweep_clear is not None:
        for d in np.linspace(distance / samples, distance, samples):
            c = target.center + direction * d
            if not sweep_clear(target.moved(float(c[0]), float(c[1]), target.theta)):
                return None
    return Fetch(direction, distance, face, turn)
