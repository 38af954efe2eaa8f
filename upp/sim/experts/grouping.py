"""Grouping expert: push the source block next to the target block, side by side and aligned.

The goal pose puts the source's centre beside one of the target's long sides, a small gap away,
with the target's yaw (mod pi); the sim's predicate asks for centres within ``grouping_eps_m``
(5 cm) and yaws within ``grouping_delta_rad`` (15 deg). The expert, as an operator would:

1. *transport*: push the source (around other blocks) to a staging point on the approach line,
   the line through the goal along the side's outward normal, ``STAGING_M`` out;
2. *approach*: push it broadside along that line, aiming at a carrot ``LOOKAHEAD_M`` ahead of
   its projection on the line, so its heading converges onto the line: a block pushed broadside
   travels across its long axis, so arriving along the side's normal means arriving parallel to
   the target;
3. *settle*: at the goal, press it against the target's side with a lever arm that turns it
   flush (the contact with the target's side finishes the alignment).

The side (the one facing the source unless it is crowded) and the slot's position along the
target are drawn per episode from the expert's seeded generator, so demonstrations vary.
"""

from __future__ import annotations

import math

import numpy as np

from upp.sim.experts.base import PushingExpert, PushIntent
from upp.sim.experts.displacement import block_route
from upp.sim.experts.geometry import Box, angle_diff_mod_pi, box_gap, unit
from upp.sim.experts.planner import path_length
from upp.sim.experts.state import PlanarState

GAP_M = 0.004
"""Aimed gap between the two blocks' long sides."""
STAGING_M = 0.10
"""Distance of the staging point out from the goal along the approach line."""
LOOKAHEAD_M = 0.05
"""Carrot distance ahead of the block's projection on the approach line."""
RUNUP_PER_LATERAL = 0.7
"""The carrot stays at least this times the block's distance from the line out along it."""
ON_LINE_M = 0.03
"""The block follows the approach line once it is this close to it (and beyond the goal)."""
SETTLE_M = 0.012
"""Within this distance of the goal along the line, press and turn the block flush."""
MIN_STAGING_M = 0.05
EDGE_MARGIN_M = 0.04
"""The approach line keeps this far inside the EE workspace (room for the pusher behind it)."""
SETTLE_TURN_RAD = math.radians(20.0)
TURN_PER_M = 14.0
"""Yaw error (rad) the broadside approach can still remove per metre of approach line left."""
TURN_ROOM_M = 0.08
"""Room needed in the direction a block is turned on the spot."""
SWEEP_CHECKED = 0.7
"""Fraction of the way to the carrot checked for collisions (the end meets the target)."""
SWEEP_GAP_M = 0.003
NEAR_M = 0.15
"""Within this route length of the staging point, push only on the long sides."""
SLOT_SHIFT_M = 0.012
"""Half range of the random shift of the slot along the target's long axis."""
APPROACH_SPEED_M_S = 0.05
SETTLE_SPEED_M_S = 0.03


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
        self.turning = False
        self.turn_sign = 1.0
        self.mode = ""

    def _staging_m(self, goal: np.ndarray, normal: np.ndarray) -> float:
        """How far out the staging point can go on the approach line while the pusher can still
        get behind the block (the line stays ``EDGE_MARGIN_M`` inside the workspace)."""
        region = self.workspace.shrunk(EDGE_MARGIN_M)
        t = STAGING_M
        while t > MIN_STAGING_M and not region.contains(goal + normal * t):
            t -= 0.01
        return t

    def _crowded(self, state: PlanarState, side: float) -> bool:
        """Whether the approach line of ``side`` (goal to staging point) is blocked by another
        block or cut short by the workspace edge."""
        assert self.task is not None and self.task.target_index is not None
        tgt, src = state.box(self.task.target_index), state.box(self.source)
        others = state.boxes(exclude=(self.source, self.task.target_index))
        goal, normal = slot_pose(tgt, src, side, self.shift_m)
        if self._staging_m(goal, normal) <= MIN_STAGING_M:
            return True
        lane = Box(
            *(goal + normal * 0.5 * STAGING_M), math.atan2(normal[1], normal[0]), 0.5 * STAGING_M, 0.06
        )
        return any(float(lane.signed_distance(b.corners()).min()) < 0.0 for b in others)

    def intent(self, state: PlanarState) -> PushIntent:
        assert self.task is not None and self.task.target_index is not None
        tgt, src = state.box(self.task.target_index), state.box(self.source)
        goal, normal = slot_pose(tgt, src, self.side, self.shift_m)
        rel = src.center - goal
        along, lateral = float(rel @ normal), float(rel @ tgt.axes[0])
        turn = angle_diff_mod_pi(tgt.theta, src.theta)
        if along < -0.01 or (
            self.mode in ("", "transport") and self._blocked(state, self._aim(goal, normal, along, lateral))
        ):
            self.turning = False
            self.mode = "transport"
            return self._transport(state, goal, normal)
        # The carrot runs LOOKAHEAD_M ahead of the block's projection on the line, but stays far
        # enough out for a block well off the line to join it heading along it.
        aim = self._aim(goal, normal, along, lateral)
        carrot_t = float((aim - goal) @ normal)
        self.route = None
        # Pure pursuit of a carrot on the approach line; a block pushed broadside heads along the
        # push, so its heading (and with it its yaw) converges onto the line. The approach removes
        # about TURN_PER_M rad of yaw error per metre: with more error than the way left allows,
        # first turn the block on the spot.
        budget = float(np.linalg.norm(aim - src.center)) + carrot_t
        allowed = max(SETTLE_TURN_RAD, TURN_PER_M * budget)
        was_turning = self.turning
        self.turning = abs(turn) > (0.6 * allowed if self.turning else allowed)
        if self.turning:
            if not was_turning:  # keep one side for the whole turn (no walking round the block)
                self.turn_sign = self._turn_sign(src, tgt)
            across = self.turn_sign * src.axes[1]
            self.mode = "turn"
            return PushIntent(across, SETTLE_SPEED_M_S, 0.05 * abs(turn), turn, True)
        if along < SETTLE_M and abs(lateral) < ON_LINE_M:
            self.mode = "settle"
            progress = abs(along) + abs(lateral) + 0.03 * abs(turn)
            return PushIntent(-normal, SETTLE_SPEED_M_S, progress, rotation_rad=turn, sides_only=True)
        speed = float(np.clip(0.02 + 0.4 * budget, 0.03, self.cfg.push_speed_m_s))
        self.mode = "pursuit"
        return PushIntent(unit(aim - src.center), speed, budget, sides_only=True)

    def _aim(self, goal: np.ndarray, normal: np.ndarray, along: float, lateral: float) -> np.ndarray:
        """The carrot on the approach line: ``LOOKAHEAD_M`` ahead of the block's projection, but
        far enough out for a block well off the line to join it heading along it."""
        carrot_t = min(
            max(along - LOOKAHEAD_M, RUNUP_PER_LATERAL * abs(lateral)), self._staging_m(goal, normal)
        )
        return goal + normal * carrot_t

    def _turn_sign(self, src: Box, tgt: Box) -> float:
        """Which way (+-1 along the block's short axis) to push a block turned on the spot: away
        from the target unless that runs into the workspace edge."""
        sign = 1.0 if float(src.axes[1] @ (src.center - tgt.center)) >= 0 else -1.0
        region = self.workspace.shrunk(EDGE_MARGIN_M)
        return sign if region.contains(src.center + sign * src.axes[1] * TURN_ROOM_M) else -sign

    def _blocked(self, state: PlanarState, aim: np.ndarray) -> bool:
        """Whether the block, sliding straight towards ``aim`` with its current yaw, would hit
        another block (the target included) before the last part of the way."""
        src = state.box(self.source)
        others = state.boxes(exclude=(self.source,))
        for t in np.linspace(0.0, SWEEP_CHECKED, 8):
            moved = src.moved(*(src.center + t * (aim - src.center)), src.theta)
            if any(box_gap(moved, o) < SWEEP_GAP_M for o in others):
                return True
        return False

    def _transport(self, state: PlanarState, goal: np.ndarray, normal: np.ndarray) -> PushIntent:
        """Push the block to the staging point, around the other blocks and the target."""
        staging = goal + normal * self._staging_m(goal, normal)
        if self.route is None:
            obstacles = [i for i in range(state.n_objects) if i != self.source]
            self.route = block_route(state, self.source, staging, self.workspace, self.rng, obstacles)
        p = state.object_poses[self.source, :2]
        while len(self.route) > 1 and np.linalg.norm(self.route[0] - p) < 0.03:
            self.route.pop(0)
        remaining = path_length(p, np.array(self.route))
        to = self.route[0] - p
        direction = unit(to) if np.linalg.norm(to) > 1e-4 else -normal
        speed = float(np.clip(0.02 + 0.5 * remaining, 0.03, self.cfg.push_speed_m_s))
        return PushIntent(direction, speed, progress_m=remaining + STAGING_M, sides_only=remaining < NEAR_M)
