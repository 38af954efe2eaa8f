"""The grouping expert's ways in to the slot beside the target: their geometry and their costing.

The slot puts the source's centre beside one of the target's long sides, a small gap away. An
:class:`Approach` brings the block in straight along that side's normal (broadside), or sliding
along the target from beyond one of its ends (end-on). :class:`WayIns` holds one episode's ways
in (the slot's shift along the target is drawn per episode) and answers, for the current state,
where each one's slot and staging point lie, what it costs to bring the block there (the route
length, more for one crowded, off the reachable workspace or fenced off), and whether the block
is already on it (within the funnel around its line, its lane clear). Which one is taken, and
when it is changed, is the expert's business (:mod:`upp.sim.experts.grouping`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upp.sim.experts.config import ApproachConfig, RouteConfig
from upp.sim.experts.displacement import find_block_route
from upp.sim.experts.planner import Workspace, path_length
from upp.sim.experts.pusher import PusherFootprint
from upp.sim.experts.state import PlanarState
from upp.sim.geometry import Box, perp


def slot_pose(
    target: Box, source: Box, side: float, shift_m: float, gap_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Goal centre (2,) for the source, ``gap_m`` beside the target's ``side``, and the outward unit
    normal (2,) of the target side it joins."""
    long_axis, short_axis = target.axes
    normal = side * short_axis
    goal = target.center + long_axis * shift_m + normal * (target.half_width_m + source.half_width_m + gap_m)
    return goal, normal


@dataclass(frozen=True)
class Approach:
    """How the block comes into the slot beside the target's ``side`` (+-1 along the target's short
    axis): straight in along the side's normal (``end`` = 0, pushed broadside), or sliding along
    the target from beyond its end ``end`` (+-1 along its long axis, pushed end-on), for when the
    area out from the side is crowded or off the workspace."""

    side: float
    end: float = 0.0

    def direction(self, target: Box) -> np.ndarray:
        """Unit vector (2,) from the slot out along the way in."""
        return self.end * target.axes[0] if self.end else self.side * target.axes[1]

    def half_extent_along(self, source: Box) -> float:
        """Half the block's extent (m) along its way in, once aligned with the target."""
        return source.half_length_m if self.end else source.half_width_m

    def half_extent_across(self, source: Box) -> float:
        """Half the width (m) of the strip the block sweeps on its way in (broadside or end-on)."""
        return source.half_width_m if self.end else source.half_length_m


APPROACHES = tuple(Approach(side, end) for side in (1.0, -1.0) for end in (0.0, 1.0, -1.0))
"""Every way in: each side of the target, broadside or from beyond either end."""


class WayIns:
    """One episode's ways in of block ``source`` to its slot beside block ``target`` (the slot
    shifted ``shift_m`` along the target): their slots, staging points, routes and costs in the
    current state. ``rng`` (the expert's) seeds the route search, so that demonstrations vary;
    ``cfg`` holds the ways' tuned numbers, ``route`` those of the block's routes."""

    def __init__(
        self,
        workspace: Workspace,
        footprint: PusherFootprint,
        source: int,
        target: int,
        shift_m: float,
        rng: np.random.Generator,
        cfg: ApproachConfig,
        route: RouteConfig,
    ) -> None:
        if source == target:
            raise ValueError(f"source and target must be different blocks, got {source} for both")
        self.workspace, self.footprint = workspace, footprint
        self.source, self.target = source, target
        self.shift_m = float(shift_m)
        self.rng = rng
        self.cfg, self.route_cfg = cfg, route

    def staging_m(self, approach: Approach) -> float:
        """Distance (m) of the staging point of ``approach`` out from its slot along its way in."""
        return self.cfg.staging_end_m if approach.end else self.cfg.staging_m

    def slot(self, state: PlanarState, approach: Approach) -> tuple[np.ndarray, np.ndarray]:
        """The goal centre (2,) and the unit direction (2,) of the way in of ``approach``."""
        tgt, src = state.box(self.target), state.box(self.source)
        goal, _ = slot_pose(tgt, src, approach.side, self.shift_m, self.cfg.gap_m)
        return goal, approach.direction(tgt)

    def staging(self, state: PlanarState, approach: Approach) -> np.ndarray:
        """The staging point (2,) of ``approach``: out from its slot along its way in."""
        goal, out = self.slot(state, approach)
        return goal + out * self.staging_m(approach)

    def route(self, state: PlanarState, staging: np.ndarray) -> list[np.ndarray] | None:
        """A clear route of the block's centre (around the other blocks and the target) to
        ``staging``, well inside the workspace (room to push from behind); None when there is none."""
        obstacles = [i for i in range(state.n_objects) if i != self.source]
        region = self.workspace.shrunk(self.cfg.route_inset_m)
        return find_block_route(state, self.source, staging, region, self.rng, self.route_cfg, obstacles)

    def cost(self, state: PlanarState, approach: Approach) -> float:
        """Route length (m) of the block to the staging point of ``approach``; ones without a clear
        route, crowded or off the reachable workspace cost more."""
        start = state.object_poses[self.source, :2]
        staging = self.staging(state, approach)
        route = self.route(state, staging)
        length = (
            path_length(start, np.array(route))
            if route
            else self.cfg.no_route_cost_m + path_length(start, staging[None])
        )
        if self.off_reach(state, approach):
            return length + self.cfg.off_reach_cost_m
        return length + (self.cfg.crowded_cost_m if self.lane_occupied(state, approach) else 0.0)

    def rank(self, state: PlanarState, approach: Approach) -> float:
        """The :meth:`cost` by which ways in are chosen: an end approach's ``end_cost_m`` more."""
        return self.cost(state, approach) + (self.cfg.end_cost_m if approach.end else 0.0)

    def crowded(self, state: PlanarState, approach: Approach) -> bool:
        """Whether the block's way in of ``approach`` (from its staging point into the slot) holds
        another block, or the staging point lies off the reachable workspace."""
        return self.off_reach(state, approach) or self.lane_occupied(state, approach)

    def off_reach(self, state: PlanarState, approach: Approach) -> bool:
        """Whether the staging point of ``approach`` lies too near the workspace edge, or the EE
        could not get behind the block there to push it in."""
        src = state.box(self.source)
        goal, out = self.slot(state, approach)
        staging = goal + out * self.staging_m(approach)
        # (an end approach's block reaches much further out than a broadside one's)
        behind = staging + out * (
            approach.half_extent_along(src) + self.footprint.radius_m + self.cfg.ee_room_m
        )
        inside = self.workspace.shrunk(self.cfg.edge_margin_m).contains(staging)
        return not (inside and self.workspace.contains(behind))

    def lane_occupied(self, state: PlanarState, approach: Approach) -> bool:
        """Whether another block lies in the way in of ``approach`` (its staging point to its slot)."""
        src = state.box(self.source)
        goal, out = self.slot(state, approach)
        staging_m = self.staging_m(approach)
        lane = Box(
            *(goal + out * 0.5 * staging_m),
            math.atan2(out[1], out[0]),
            0.5 * staging_m + approach.half_extent_along(src),
            approach.half_extent_across(src),
        )
        others = state.boxes(exclude=(self.source, self.target))
        return any(float(lane.signed_distance(b.corners()).min()) < 0.0 for b in others)

    def ready(
        self, state: PlanarState, src: Box, approach: Approach, slack_m: float = 0.0
    ) -> tuple[bool, float, float]:
        """Whether the block is on the way in of ``approach`` (out from its slot, within the
        funnel around its line, widened by ``slack_m``) with its lane clear (by ``lane_margin_m``
        less ``slack_m``), and its distances (m) out from the slot and across the line. The
        slack keeps a block already being pursued on its way in: at the edge of the lane's margin
        it otherwise went from pursuit to transport and back, neither bringing it in."""
        if not math.isfinite(slack_m) or slack_m < 0.0:
            raise ValueError(f"slack_m must be a finite distance >= 0 m, got {slack_m!r}")
        goal, way_out = self.slot(state, approach)
        rel = src.center - goal
        out, lateral = float(rel @ way_out), float(rel @ perp(way_out))
        c = self.cfg
        along_max, funnel = (
            (c.line_along_end_m, c.line_funnel_end) if approach.end else (c.line_along_m, c.line_funnel)
        )
        on_line = (
            c.line_out_min_m < out < c.line_out_max_m and abs(lateral) < along_max + funnel * out + slack_m
        )
        margin_m = max(c.lane_margin_m - slack_m, 0.0)
        return on_line and self.lane_clear(state, src, goal, approach, margin_m), out, lateral

    def lane_clear(
        self,
        state: PlanarState,
        src: Box,
        goal: np.ndarray,
        approach: Approach,
        margin_m: float | None = None,
    ) -> bool:
        """Whether the block can travel from where it is to the slot of ``approach`` without
        sweeping another block (``margin_m`` clear of it, by default ``lane_margin_m``)."""
        if margin_m is None:
            margin_m = self.cfg.lane_margin_m
        d = goal - src.center
        length = float(np.linalg.norm(d))
        if length < 1e-3:
            return True
        lane = Box(
            *(0.5 * (src.center + goal)),
            math.atan2(d[1], d[0]),
            0.5 * length,
            approach.half_extent_across(src) + margin_m,
        )
        others = state.boxes(exclude=(self.source, self.target))
        return all(float(lane.signed_distance(b.corners()).min()) > 0.0 for b in others)
