"""Grouping expert: push the source block next to the target block, side by side and aligned.

The goal pose puts the source's centre beside one of the target's long sides, a small gap away,
with the target's yaw (mod pi); the sim's predicate asks for centres within ``grouping_eps_m``
(5 cm) and yaws within ``grouping_delta_rad`` (15 deg). The expert works as an operator would:

1. *transport*: push the source (orientation free, around the other blocks and the target) to a
   staging point ``STAGING_M`` out from the goal on the chosen side;
2. near the slot, correct one error at a time, most important first, each with its own push
   (in the target's frame: yaw, position along the target, distance from it):

   - *turn*: push a long side with a lever arm until the yaw matches the target's (mod pi),
     broadside and away from the target (unless the workspace edge is there);
   - *slide*: push an end so the block slides along its long axis, now parallel to the target,
     until it is abreast of the slot;
   - *press*: push the outer long side towards the target until the block sits beside it; the
     lever arm keeps the yaw, and flush contact with the target's side finishes the alignment.

   Hysteresis on each error (enter above, leave below a smaller bound) keeps the expert from
   dithering between pushes; every push keeps the yaw with a lever arm.

The side (the one facing the source unless it is crowded or cut short by the workspace edge) and
the slot's position along the target are drawn per episode from the expert's seeded generator,
so demonstrations vary.
"""

from __future__ import annotations

import math

import numpy as np

from upp.sim.experts.base import PushingExpert
from upp.sim.experts.config import PushIntent
from upp.sim.experts.displacement import block_route
from upp.sim.experts.geometry import Box, angle_diff_mod_pi, box_gap, unit
from upp.sim.experts.planner import path_length
from upp.sim.experts.state import PlanarState

GAP_M = 0.004
"""Aimed gap between the two blocks' long sides."""
STAGING_M = 0.07
"""Distance of the staging point out from the goal along the side's normal."""
EDGE_MARGIN_M = 0.04
"""The staging point keeps this far inside the EE workspace (room for the pusher behind it)."""
SLOT_SHIFT_M = 0.008
"""Half range of the random shift of the slot along the target's long axis."""
NEAR_ALONG_M = (-0.01, 0.22)
NEAR_LATERAL_M = 0.15
"""The near field, in the target's frame: distance out from the goal line, and along the target."""
SWITCH_M = 0.03
"""Aim at the next route point once the block's centre is this close to the current one."""
TURN_RAD = (math.radians(14.0), math.radians(6.0))
SLIDE_M = (0.025, 0.01)
"""(enter, leave) bounds of the yaw and along-target errors that start and end a turn or slide."""
TURN_SPEED_M_S = 0.05
PRESS_SPEED_M_S = 0.04
TURN_ROOM_M = 0.08
"""Room needed in the direction a block is turned."""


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
        if self._crowded(state, near_side) and not self._crowded(state, -near_side):
            self.side = -near_side
        self.route: list[np.ndarray] | None = None
        self.mode = ""
        self.turn_sign = 1.0

    def _crowded(self, state: PlanarState, side: float) -> bool:
        """Whether the staging area of ``side`` holds another block or lies off the reachable workspace."""
        assert self.task is not None and self.task.target_index is not None
        tgt, src = state.box(self.task.target_index), state.box(self.source)
        goal, normal = slot_pose(tgt, src, side, self.shift_m)
        staging = goal + normal * STAGING_M
        if not self.workspace.shrunk(EDGE_MARGIN_M).contains(staging):
            return True
        lane = Box(
            *(goal + normal * 0.5 * STAGING_M),
            tgt.theta,
            src.half_length_m,
            0.5 * STAGING_M + src.half_width_m,
        )
        others = state.boxes(exclude=(self.source, self.task.target_index))
        return any(float(lane.signed_distance(b.corners()).min()) < 0.0 for b in others)

    # ----------------------------------------------------------------- intent
    def intent(self, state: PlanarState) -> PushIntent:
        assert self.task is not None and self.task.target_index is not None
        tgt, src = state.box(self.task.target_index), state.box(self.source)
        goal, normal = slot_pose(tgt, src, self.side, self.shift_m)
        rel = src.center - goal
        along, lateral = float(rel @ normal), float(rel @ tgt.axes[0])
        turn = angle_diff_mod_pi(tgt.theta, src.theta)
        near = NEAR_ALONG_M[0] < along < NEAR_ALONG_M[1] and abs(lateral) < NEAR_LATERAL_M
        if not near and self.mode != "turn":
            if self.mode != "transport":
                self.mode, self.route = "transport", None  # (re-)enter: plan a new route
            return self._transport(state, goal + normal * STAGING_M)
        self.route = None
        # One error at a time, most important first, with hysteresis.
        if abs(turn) > TURN_RAD[0] or (self.mode == "turn" and abs(turn) > TURN_RAD[1]):
            if self.mode != "turn":
                self.turn_sign = self._turn_sign(state, src, tgt)
                self.mode = "turn"
            return PushIntent(self.turn_sign * src.axes[1], TURN_SPEED_M_S, 0.05 * abs(turn), turn, True)
        if abs(lateral) > SLIDE_M[0] or (self.mode == "slide" and abs(lateral) > SLIDE_M[1]):
            self.mode = "slide"
            return PushIntent(-math.copysign(1.0, lateral) * tgt.axes[0], TURN_SPEED_M_S, abs(lateral), turn)
        self.mode = "press"
        dist = float(np.linalg.norm(rel))
        direction = unit(goal - src.center) if dist > 1e-3 else -normal
        return PushIntent(
            direction, PRESS_SPEED_M_S, along + abs(lateral), rotation_rad=turn, sides_only=True
        )

    def alternative_intent(self, state: PlanarState) -> PushIntent | None:
        """Turning: if the preferred side cannot be reached, turn the block from the other one."""
        if self.mode != "turn":
            return None
        self.turn_sign = -self.turn_sign
        return self.intent(state)

    def _transport(self, state: PlanarState, staging: np.ndarray) -> PushIntent:
        """Follow a route (around the other blocks and the target) to the staging point."""
        p = state.object_poses[self.source, :2]
        if not self.route:
            obstacles = [i for i in range(state.n_objects) if i != self.source]
            self.route = block_route(state, self.source, staging, self.workspace, self.rng, obstacles)
        self.route[-1] = staging  # the target may have moved a little
        while len(self.route) > 1 and np.linalg.norm(self.route[0] - p) < SWITCH_M:
            self.route.pop(0)
        remaining = path_length(p, np.array(self.route))
        to = self.route[0] - p
        direction = unit(to) if np.linalg.norm(to) > 1e-4 else unit(staging - p + 1e-9)
        speed = float(np.clip(0.02 + 0.5 * remaining, 0.03, self.cfg.push_speed_m_s))
        return PushIntent(direction, speed, progress_m=remaining + STAGING_M)

    def _turn_sign(self, state: PlanarState, src: Box, tgt: Box) -> float:
        """Which way (+-1 along the block's short axis) to push a block being turned: away from
        the target, unless that way is blocked by another block or the workspace edge."""
        away = 1.0 if float(src.axes[1] @ (src.center - tgt.center)) >= 0 else -1.0
        region = self.workspace.shrunk(EDGE_MARGIN_M)
        others = state.boxes(exclude=(self.source,))
        for sign in (away, -away):
            path = [src.center + sign * src.axes[1] * d for d in np.linspace(0.02, TURN_ROOM_M, 4)]
            if region.contains(path[-1]) and all(
                box_gap(src.moved(*c, src.theta), o) > 0.005 for c in path for o in others
            ):
                return sign
        return away
