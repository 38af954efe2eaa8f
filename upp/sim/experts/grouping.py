"""Grouping expert: push the source block next to the target block, side by side and aligned.

The goal pose puts the source's centre beside the target's long side, a small gap away, with the
target's yaw (mod pi); the sim's predicate asks for centres within ``grouping_eps_m`` (5 cm) and
yaws within ``grouping_delta_rad`` (15 deg). The expert, as an operator would:

1. *transport*: push the source towards a staging point a few centimetres out from the goal on
   the same side, turning it towards the target's yaw on the way (contact offset = lever arm);
2. *close*: once it sits in the corridor in front of the goal and is roughly aligned, push it
   broadside into place; flush contact with the target's side finishes the alignment.

The side (the one facing the source unless it is crowded) and the slot's position along the
target are chosen per episode with the seeded generator, so demonstrations vary.
"""

from __future__ import annotations

import math

import numpy as np

from upp.sim.experts.base import PushingExpert, PushIntent
from upp.sim.experts.geometry import Box, angle_diff_mod_pi, unit
from upp.sim.experts.state import PlanarState

GAP_M = 0.004
"""Aimed gap between the two blocks' long sides."""
STAGING_M = 0.05
"""Distance of the staging point out from the goal along the side's normal."""
SLOT_SHIFT_M = 0.012
"""Half range of the random shift of the slot along the target's long axis."""
CORRIDOR_LATERAL_M = 0.015
CORRIDOR_ANGLE_RAD = math.radians(10.0)
LEAVE_LATERAL_M = 0.03
LEAVE_ANGLE_RAD = math.radians(22.0)
CLOSE_SPEED_M_S = 0.04


def slot_pose(target: Box, source: Box, side: float, shift_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Goal centre (2,) for the source and the outward unit normal (2,) of the target side it joins."""
    long_axis, short_axis = target.axes
    normal = side * short_axis
    goal = target.center + long_axis * shift_m + normal * (target.half_width_m + source.half_width_m + GAP_M)
    return goal, normal


class GroupingExpert(PushingExpert):
    """Bring the source block beside the target block with the same yaw (mod pi)."""

    task_name = "grouping"

    def on_reset(self, state: PlanarState) -> None:
        assert self.task is not None and self.task.target_index is not None
        tgt, src = state.box(self.task.target_index), state.box(self.source)
        near_side = 1.0 if float((src.center - tgt.center) @ tgt.axes[1]) >= 0 else -1.0
        self.shift_m = float(self.rng.uniform(-SLOT_SHIFT_M, SLOT_SHIFT_M))
        self.side = near_side
        others = state.boxes(exclude=(self.source, self.task.target_index))
        goal, normal = slot_pose(tgt, src, near_side, self.shift_m)
        slot = src.moved(*(goal + normal * 0.5 * STAGING_M), tgt.theta)
        if any(slot.signed_distance(b.corners()).min() < 0.01 for b in others):
            self.side = -near_side  # the near side is crowded: join the far one
        self.closing = False

    def intent(self, state: PlanarState) -> PushIntent:
        assert self.task is not None and self.task.target_index is not None
        tgt, src = state.box(self.task.target_index), state.box(self.source)
        goal, normal = slot_pose(tgt, src, self.side, self.shift_m)
        rel = src.center - goal
        along, lateral = float(rel @ normal), float(rel @ tgt.axes[0])
        turn = angle_diff_mod_pi(tgt.theta, src.theta)
        if self.closing:
            self.closing = abs(lateral) < LEAVE_LATERAL_M and abs(turn) < LEAVE_ANGLE_RAD and along > -0.02
        else:
            self.closing = (
                abs(lateral) < CORRIDOR_LATERAL_M and abs(turn) < CORRIDOR_ANGLE_RAD and along > -0.01
            )
        dist_goal = float(np.linalg.norm(rel))
        if self.closing:
            direction = unit(goal - src.center) if dist_goal > 1e-4 else -normal
            return PushIntent(direction, CLOSE_SPEED_M_S, progress_m=dist_goal, rotation_rad=turn)
        staging = goal + normal * STAGING_M
        to_stage = staging - src.center
        d_stage = float(np.linalg.norm(to_stage))
        # Near the staging point but still misaligned: keep easing it towards the goal while turning.
        direction = unit(to_stage) if d_stage > 0.01 else unit(goal - src.center)
        speed = float(np.clip(0.02 + 0.5 * d_stage, 0.03, self.cfg.push_speed_m_s))
        progress = d_stage + STAGING_M + 0.03 * abs(turn)
        return PushIntent(direction, speed, progress_m=progress, rotation_rad=turn)
