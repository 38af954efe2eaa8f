"""Grouping expert: push the source block next to the target block, side by side and aligned.

The goal pose puts the source's centre beside one of the target's long sides, a small gap away,
with the target's yaw (mod pi); the sim's predicate asks for centres within ``grouping_eps_m``
(5 cm) and yaws within ``grouping_delta_rad`` (15 deg). The expert works as an operator would,
one error at a time, most important first:

1. *turn* (yaw error above ``TURN_RAD``, with hysteresis): push a long side with a lever arm, the
   block sliding sideways towards the staging point (unless another block or the workspace edge
   is that way), until the yaw matches the target's (mod pi);
2. *transport*: push the block, its yaw held, along a clear route (around the other blocks and the
   target, well inside the workspace) to a staging point ``STAGING_M`` out from the slot;
3. *pursue*: once the block is out from the slot and within a funnel around the approach line (the
   line out from the slot along the side's normal) with nothing in the way, push it towards a
   point ``LOOKAHEAD_M`` ahead on that line, correcting the yaw on the way;
4. *press*: on the line and close, push a long side into the slot; flush contact with the target's
   side finishes the alignment.

The side is the one whose staging point the block reaches by the shorter clear route (crowded or
unreachable sides cost more; a near tie is broken at random), and the slot's position along the
target is drawn per episode from the expert's seeded generator, so demonstrations vary.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from upp.sim.experts.base import PushingExpert
from upp.sim.experts.config import PushIntent
from upp.sim.experts.displacement import block_route
from upp.sim.experts.geometry import Box, angle_diff_mod_pi, cross2, unit
from upp.sim.experts.planner import Workspace, path_length, point_ahead
from upp.sim.experts.state import PlanarState

GAP_M = 0.004
"""Aimed gap between the two blocks' long sides."""
STAGING_M = 0.08
"""Distance of the staging point out from the goal along the side's normal."""
EDGE_MARGIN_M = 0.04
"""The staging point keeps this far inside the EE workspace (room for the pusher behind it)."""
SIDE_TIE_M = 0.03
"""Route lengths to the two sides' staging points this close count as a tie (either side)."""
CROWDED_COST_M = 0.3
"""Extra cost of a side whose staging area is crowded or off the reachable workspace."""
ROUTE_INSET_M = 0.03
"""The block's route keeps this much further inside the workspace than displacement's."""
ROUTE_STRAY_M = 0.05
"""Re-plan the route when the block is this far from it."""
LOOKAHEAD_M = 0.05
"""How far ahead on its route the pursued point runs."""
SLOT_SHIFT_M = 0.008
"""Half range of the random shift of the slot along the target's long axis."""
LINE_OUT_M = (0.01, 0.30)
LINE_ALONG_M = 0.02
LINE_FUNNEL = 0.5
"""The block heads for the slot directly when it is out from it (beyond ``LINE_OUT_M[0]``) and
within ``LINE_ALONG_M + LINE_FUNNEL * out`` of the approach line, along the target."""
LINE_HYSTERESIS_M = 0.03
"""Once heading for the slot, the funnel is this much wider (no flip-flop at its edge)."""
LINE_HEADING_RAD = math.radians(30.0)
"""Largest angle between the heading into the slot and the side's normal (the lateral correction)."""
TURN_RAD = (math.radians(50.0), math.radians(20.0))
"""(enter, leave) bounds of the angle between the travel and the nearest long side's push that
start and end a turn on the spot (a push near one end of the side): broadside travel needs the
block's long axis across the travel."""
TURN_SPEED_M_S = 0.05
TURN_LEVER_M = 0.045
"""Lever arm (contact offset) of a turn: as far out along the side as the pads fit."""
PRESS_OUT_M = 0.05
PRESS_ALONG_M = 0.02
"""Close to the slot and on the line: press straight into the slot, turning to the target's yaw."""
PRESS_SPEED_M_S = 0.04
SLIDE_OUT_M = 0.012
"""Beside the target but too far along it: push an end to slide the block along the target."""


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
        # The side whose staging point the block reaches by the shorter clear route (the near
        # side on a near tie, broken at random so that demonstrations vary).
        cost = {side: self._side_cost(state, side) for side in (near_side, -near_side)}
        tie = abs(cost[near_side] - cost[-near_side]) < SIDE_TIE_M
        self.side = (
            (near_side if self.rng.random() < 0.7 else -near_side) if tie else min(cost, key=cost.__getitem__)
        )
        self.route: list[np.ndarray] | None = None
        self.mode = ""
        self.turning = False
        self.turn_side = 1.0

    def _side_cost(self, state: PlanarState, side: float) -> float:
        """Route length (m) of the block to the staging point of ``side``; crowded sides cost more."""
        assert self.task is not None and self.task.target_index is not None
        tgt, src = state.box(self.task.target_index), state.box(self.source)
        goal, normal = slot_pose(tgt, src, side, self.shift_m)
        staging = goal + normal * STAGING_M
        obstacles = [i for i in range(state.n_objects) if i != self.source]
        route = block_route(state, self.source, staging, self._route_region(), self.rng, obstacles)
        return path_length(src.center, np.array(route)) + (
            CROWDED_COST_M if self._crowded(state, side) else 0.0
        )

    def _route_region(self) -> Workspace:
        """Where the block's route may run: well inside the workspace (room to push from behind)."""
        return self.workspace.shrunk(ROUTE_INSET_M)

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
        out, along = float(rel @ normal), float(rel @ tgt.axes[0])
        turn = angle_diff_mod_pi(tgt.theta, src.theta)
        if self._pressing(out, along):
            self.mode, self.route, self.turning = "press", None, False
            dist = float(np.linalg.norm(rel))
            direction = unit(goal - src.center) if dist > 1e-3 else -normal
            return PushIntent(direction, PRESS_SPEED_M_S, out + abs(along), turn, sides_only=True)
        if -0.01 < out < SLIDE_OUT_M and abs(along) < 0.15:
            # Beside the target (flush: aligned) but off the slot: slide it along the target.
            self.mode, self.route, self.turning = "slide", None, False
            direction = -math.copysign(1.0, along) * tgt.axes[0]
            return PushIntent(direction, PRESS_SPEED_M_S, abs(along), turn)
        if self._on_line(out, along) and self._lane_clear(state, src, goal):
            self.mode, self.route = "line", None
            direction, speed, progress = self._line(tgt, goal, normal, out, along)
        else:
            if self.mode != "transport" or self._strayed(src.center):
                self.mode = "transport"  # (re-)enter: plan a new route
                self.route = self._plan_route(state, goal, normal)
            assert self.route is not None
            self.route[-2:] = [goal + normal * STAGING_M, goal]  # the target may have moved a little
            aim, remaining = point_ahead(src.center, np.array(self.route), LOOKAHEAD_M)
            to = aim - src.center
            direction = unit(to) if np.linalg.norm(to) > 1e-4 else -normal
            speed = float(np.clip(0.02 + 0.5 * remaining, 0.03, self.cfg.push_speed_m_s))
            progress = remaining
        return self._broadside(src, direction, speed, progress)

    def _broadside(self, src: Box, direction: np.ndarray, speed: float, progress: float) -> PushIntent:
        """Travel along ``direction`` broadside (a long side pushed, the block steered square to the
        travel); when the block lies too far from across the travel, first turn it on the spot."""
        if not self.turning:  # a turn keeps its side (near 90 degrees either would do)
            self.turn_side = 1.0 if float(src.axes[1] @ direction) >= 0 else -1.0
        push = self.turn_side * src.axes[1]
        across = math.atan2(cross2(push, direction), float(push @ direction))
        bound = TURN_RAD[1] if self.turning else TURN_RAD[0]
        self.turning = abs(across) > bound
        if self.turning:
            return PushIntent(push, TURN_SPEED_M_S, 0.05 * abs(across), across, True, TURN_LEVER_M)
        return PushIntent(direction, speed, progress, None, sides_only=True)

    def _line(
        self, tgt: Box, goal: np.ndarray, normal: np.ndarray, out: float, along: float
    ) -> tuple[np.ndarray, float, float]:
        """Heading (2,), speed and progress into the slot along its approach line, bent by at most
        ``LINE_HEADING_RAD`` towards the line to take out the error along the target."""
        bend = float(np.clip(math.atan2(-along, max(out, 0.02)), -LINE_HEADING_RAD, LINE_HEADING_RAD))
        direction = -normal * math.cos(bend) + tgt.axes[0] * math.sin(bend)
        speed = float(np.clip(0.02 + 0.5 * out, 0.03, self.cfg.push_speed_m_s))
        return direction, speed, out + abs(along)

    def _plan_route(self, state: PlanarState, goal: np.ndarray, normal: np.ndarray) -> list[np.ndarray]:
        """The block's route (polyline from where it is) around the other blocks and the target to
        the staging point, then into the slot."""
        obstacles = [i for i in range(state.n_objects) if i != self.source]
        staging = goal + normal * STAGING_M
        route = block_route(state, self.source, staging, self._route_region(), self.rng, obstacles)
        return [state.object_poses[self.source, :2].copy(), *route, goal]

    def _on_line(self, out: float, along: float) -> bool:
        """Out from the slot and within the funnel around its approach line (wider once on it)."""
        slack = LINE_HYSTERESIS_M if self.mode == "line" else 0.0
        return LINE_OUT_M[0] < out < LINE_OUT_M[1] and abs(along) < LINE_ALONG_M + slack + LINE_FUNNEL * out

    def _pressing(self, out: float, along: float) -> bool:
        """Close to the slot and about on the approach line (with hysteresis once pressing)."""
        grow = 1.5 if self.mode == "press" else 1.0
        return SLIDE_OUT_M - 0.02 < out < PRESS_OUT_M * grow and abs(along) < PRESS_ALONG_M * grow

    def _strayed(self, p: np.ndarray) -> bool:
        """Whether the block has left its route by more than ``ROUTE_STRAY_M``."""
        if not self.route:
            return True
        nearest, _ = point_ahead(p, np.array(self.route), 0.0)
        return float(np.linalg.norm(nearest - p)) > ROUTE_STRAY_M

    def _lane_clear(self, state: PlanarState, src: Box, goal: np.ndarray) -> bool:
        """Whether the block can travel from where it is to the slot without sweeping another block."""
        assert self.task is not None
        d = goal - src.center
        length = float(np.linalg.norm(d))
        if length < 1e-3:
            return True
        lane = Box(
            *(0.5 * (src.center + goal)),
            math.atan2(d[1], d[0]),
            0.5 * length,
            src.half_length_m + 0.005,
        )
        others = state.boxes(exclude=(self.source, self.task.target_index))
        return all(float(lane.signed_distance(b.corners()).min()) > 0.0 for b in others)

    def alternative_intent(self, state: PlanarState) -> PushIntent | None:
        """When no long side suits (blocked by a neighbour or out of reach): turn the block from
        its other long side, or travel pushing any face."""
        intent = self.intent(state)
        if self.turning:
            return dataclasses.replace(intent, direction=-intent.direction)
        return dataclasses.replace(intent, sides_only=False)
