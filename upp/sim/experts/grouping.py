"""Grouping expert: push the source block next to the target block, side by side and aligned.

The goal pose puts the source's centre beside one of the target's long sides, a small gap away,
with the target's yaw (mod pi); the sim's predicate asks for centres within ``grouping_eps_m``
(5 cm) and yaws within ``grouping_delta_rad`` (15 deg).

A block pushed broadside travels across its long axis, and the push steers it (``base``): its
heading follows the direction it is driven in. So the expert drives the block along a route that
*ends with a straight run along the approach line* (the line through the goal along the side's
outward normal): however the block arrives at the start of that run, it finishes it heading along
the normal, i.e. parallel to the target. As an operator would:

1. *transport*: push the source around the other blocks (and the target) to the far end of the
   approach line, ``APPROACH_M`` out from the goal (shorter where the workspace edge is closer);
2. *approach*: push it broadside down the line towards the goal;
3. *settle*: at the goal, press it against the target's side with a lever arm that turns it
   flush (the contact with the target's side finishes the alignment);
4. should it still arrive badly misaligned, push it back out while turning it and run the line
   again.

The side (the one facing the source unless it is crowded or cut short by the workspace edge) and
the slot's position along the target are drawn per episode from the expert's seeded generator,
so demonstrations vary.
"""

from __future__ import annotations

import math

import numpy as np

from upp.sim.experts.base import PushingExpert, PushIntent
from upp.sim.experts.displacement import block_route
from upp.sim.experts.geometry import Box, angle_diff_mod_pi, unit
from upp.sim.experts.planner import path_length
from upp.sim.experts.state import PlanarState

GAP_M = 0.004
"""Aimed gap between the two blocks' long sides."""
APPROACH_M = 0.14
"""Length of the straight approach run along the line (room to steer the yaw onto the target's)."""
MIN_APPROACH_M = 0.07
EDGE_MARGIN_M = 0.04
"""The approach line keeps this far inside the EE workspace (room for the pusher behind it)."""
SLOT_SHIFT_M = 0.006
"""Half range of the random shift of the slot along the target's long axis."""
SWITCH_M = 0.03
"""Aim at the next route point once the block's centre is this close to the current one."""
STRAY_M = 0.06
"""Re-route when the block is this far off its route."""
ON_LINE_M = 0.06
"""The block follows the approach line within this lateral distance (plus half its distance out)."""
LINE_BEYOND_M = 0.12
"""... and up to this far beyond the line's far end."""
LOOKAHEAD_M = 0.06
"""On the line, aim this far ahead of the block's projection on it (pure pursuit)."""
SETTLE_M = 0.015
"""Within this distance of the goal along the line, press and turn the block flush."""
MISALIGNED_RAD = math.radians(25.0)
TURN_PER_M = 10.0
"""On the line, the broadside push can remove about TURN_PER_M rad of yaw error per metre left;
with more error than that (and at least MISALIGNED_RAD), back out turning and run the line again."""
ALIGNED_RAD = math.radians(8.0)
TURN_ROOM_M = 0.08
"""Room needed in the direction a block is turned."""
MAX_TURN_TRAVEL_M = 0.12
"""A turn ends once the block is aligned or has travelled this far."""
APPROACH_SPEED_M_S = 0.05
SETTLE_SPEED_M_S = 0.03
TURN_SPEED_M_S = 0.05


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
        self.route: list[np.ndarray] | None = None  # free part of the route, to the line's far end
        self.mode = ""
        self.turn_sign = 1.0
        self.leg_start = src.center.copy()
        self.turn_from = src.center.copy()

    # ----------------------------------------------------------------- geometry of the slot
    def _slot(self, state: PlanarState) -> tuple[np.ndarray, np.ndarray, float]:
        """Goal (2,), side normal (2,) and approach run length for the current target pose."""
        assert self.task is not None and self.task.target_index is not None
        goal, normal = slot_pose(
            state.box(self.task.target_index), state.box(self.source), self.side, self.shift_m
        )
        return goal, normal, self._approach_m(goal, normal)

    def _approach_m(self, goal: np.ndarray, normal: np.ndarray) -> float:
        """How far out the approach line may start while the pusher can still get behind the
        block there (the line stays ``EDGE_MARGIN_M`` inside the workspace)."""
        region = self.workspace.shrunk(EDGE_MARGIN_M)
        t = APPROACH_M
        while t > MIN_APPROACH_M and not region.contains(goal + normal * t):
            t -= 0.01
        return t

    def _crowded(self, state: PlanarState, side: float) -> bool:
        """Whether the approach line of ``side`` is blocked by another block or cut short by the
        workspace edge."""
        assert self.task is not None and self.task.target_index is not None
        tgt, src = state.box(self.task.target_index), state.box(self.source)
        others = state.boxes(exclude=(self.source, self.task.target_index))
        goal, normal = slot_pose(tgt, src, side, self.shift_m)
        run = self._approach_m(goal, normal)
        if not self.workspace.shrunk(EDGE_MARGIN_M).contains(goal + normal * run):
            return True
        lane = Box(
            *(goal + normal * 0.5 * run), math.atan2(normal[1], normal[0]), 0.5 * run, src.half_length_m
        )
        return any(float(lane.signed_distance(b.corners()).min()) < 0.0 for b in others)

    # ----------------------------------------------------------------- intent
    def intent(self, state: PlanarState) -> PushIntent:
        assert self.task is not None and self.task.target_index is not None
        tgt, src = state.box(self.task.target_index), state.box(self.source)
        goal, normal, run = self._slot(state)
        rel = src.center - goal
        along, lateral = float(rel @ normal), float(rel @ tgt.axes[0])
        turn = angle_diff_mod_pi(tgt.theta, src.theta)
        line_start = goal + normal * run
        on_line = abs(lateral) < ON_LINE_M + 0.5 * max(along, 0.0) and -0.01 < along < run + LINE_BEYOND_M

        if self.mode == "turn":
            if abs(turn) > ALIGNED_RAD and np.linalg.norm(src.center - self.turn_from) < MAX_TURN_TRAVEL_M:
                return self._turning(src, turn)
            self.mode = ""  # turned: run the line again from its far end
        if self.mode in ("line", "settle"):
            if not on_line:
                self.mode, self.route = "transport", None
        elif self.mode == "transport":
            assert self.route is not None
            if len(self.route) == 1 and np.linalg.norm(src.center - line_start) < SWITCH_M:
                self.mode = "line"
        else:  # episode start, or after turning
            self.mode = "line" if on_line and along < run else "transport"
            self.route = None
        if self.mode == "transport":
            return self._transport(state, line_start, run)

        if abs(turn) > max(MISALIGNED_RAD, TURN_PER_M * (along - SETTLE_M)):
            self.mode = "turn"
            self.turn_sign = self._turn_sign(src, tgt)
            self.turn_from = src.center.copy()
            self.stats.count("back_out")
            return self._turning(src, turn)
        if along < SETTLE_M:
            self.mode = "settle"
            progress = abs(along) + abs(lateral) + 0.03 * abs(turn)
            return PushIntent(-normal, SETTLE_SPEED_M_S, progress, rotation_rad=turn, sides_only=True)
        self.mode = "line"
        aim = goal + normal * max(along - LOOKAHEAD_M, 0.0)  # pursuit of a carrot on the line
        return PushIntent(unit(aim - src.center), APPROACH_SPEED_M_S, along + abs(lateral), sides_only=True)

    def _turning(self, src: Box, turn: float) -> PushIntent:
        """Push the block broadside (away from the target) with a lever arm that turns it."""
        return PushIntent(self.turn_sign * src.axes[1], TURN_SPEED_M_S, 0.05 * abs(turn), turn, True)

    def _transport(self, state: PlanarState, line_start: np.ndarray, run: float) -> PushIntent:
        """Follow the route (around the other blocks and the target) to the line's far end."""
        p = state.object_poses[self.source, :2]
        if not self.route or self._strayed(p):
            obstacles = [i for i in range(state.n_objects) if i != self.source]
            self.route = block_route(state, self.source, line_start, self.workspace, self.rng, obstacles)
            self.leg_start = p.copy()
        self.route[-1] = line_start  # the target may have moved a little
        while len(self.route) > 1 and np.linalg.norm(self.route[0] - p) < SWITCH_M:
            self.leg_start = self.route.pop(0)
        remaining = path_length(p, np.array(self.route))
        to = self.route[0] - p
        direction = unit(to) if np.linalg.norm(to) > 1e-4 else unit(line_start - self.leg_start + 1e-9)
        speed = float(np.clip(0.02 + 0.5 * remaining, 0.03, self.cfg.push_speed_m_s))
        return PushIntent(direction, speed, progress_m=remaining + run)

    def _strayed(self, p: np.ndarray) -> bool:
        """Whether the block is more than ``STRAY_M`` off the route leg it is on."""
        assert self.route
        a, b = self.leg_start, self.route[0]
        ab = b - a
        t = float(np.clip((p - a) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
        return float(np.linalg.norm(p - (a + t * ab))) > STRAY_M

    def _turn_sign(self, src: Box, tgt: Box) -> float:
        """Which way (+-1 along the block's short axis) to push a block being turned: away from
        the target unless that runs into the workspace edge."""
        sign = 1.0 if float(src.axes[1] @ (src.center - tgt.center)) >= 0 else -1.0
        region = self.workspace.shrunk(EDGE_MARGIN_M)
        return sign if region.contains(src.center + sign * src.axes[1] * TURN_ROOM_M) else -sign
