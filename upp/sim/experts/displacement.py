"""Displacement expert: push the prompted block to the prompted table point.

The block's centre follows a route to the goal that keeps the block's sweep clear of the other
blocks (planned once per episode, re-planned if the block strays far from it); the pusher drives
the centre along the route's current leg, and slows down as the block nears the goal.
"""

from __future__ import annotations

import numpy as np

from upp.sim.experts.base import PushingExpert
from upp.sim.experts.config import PushIntent, RouteConfig
from upp.sim.experts.planner import NoPathError, Workspace, path_length, plan_path
from upp.sim.experts.state import PlanarState
from upp.sim.geometry import unit


def find_block_route(
    state: PlanarState,
    source: int,
    goal_xy_m: np.ndarray,
    workspace: Workspace,
    rng: np.random.Generator,
    cfg: RouteConfig,
    obstacles: list[int] | None = None,
) -> list[np.ndarray] | None:
    """Waypoints for the block's centre from where it is to ``goal_xy_m`` that keep it clear of the
    ``obstacles`` (default: every other block): first with room for a broadside sweep, then for an
    end-on one (``cfg``'s clearances); None when neither fits inside ``workspace`` (less
    ``cfg.edge_margin_m`` for the pusher)."""
    keep = obstacles if obstacles is not None else [i for i in range(state.n_objects) if i != source]
    others = state.boxes(exclude=tuple(i for i in range(state.n_objects) if i not in keep))
    start = state.object_poses[source, :2]
    half_length, half_width = state.half_extents[source]
    # The pusher must get behind the block, so the block's route keeps off the workspace edge.
    region = workspace.shrunk(cfg.edge_margin_m)
    for clearance in (half_length + cfg.broadside_clearance_m, half_width + cfg.end_on_clearance_m):
        try:
            return list(plan_path(start, goal_xy_m, others, clearance, region, rng, jitter=cfg.jitter))
        except NoPathError:
            continue
    return None


def block_route(
    state: PlanarState,
    source: int,
    goal_xy_m: np.ndarray,
    workspace: Workspace,
    rng: np.random.Generator,
    cfg: RouteConfig,
    obstacles: list[int] | None = None,
) -> list[np.ndarray]:
    """:func:`find_block_route`, else straight to the goal."""
    route = find_block_route(state, source, goal_xy_m, workspace, rng, cfg, obstacles)
    return route if route is not None else [np.asarray(goal_xy_m, dtype=np.float64)]


class DisplacementExpert(PushingExpert):
    """Push the source block until its centre is at ``task.goal_xy_m``."""

    task_name = "displacement"
    guards_edges = False
    """Its goals may lie as little as the scene's reach margin (3 cm) inside the workspace."""

    def on_reset(self, state: PlanarState) -> None:
        assert self.task is not None and self.task.goal_xy_m is not None
        self.goal = np.asarray(self.task.goal_xy_m, dtype=np.float64)
        self.route = block_route(state, self.source, self.goal, self.workspace, self.rng, self.cfg.route)

    def intent(self, state: PlanarState) -> PushIntent:
        d = self.cfg.displacement
        p = state.object_poses[self.source, :2]
        while len(self.route) > 1 and np.linalg.norm(self.route[0] - p) < d.switch_m:
            self.route.pop(0)
        if len(self.route) > 1 and np.linalg.norm(self.route[0] - p) > d.stray_m + d.switch_m:
            self.route = block_route(state, self.source, self.goal, self.workspace, self.rng, self.cfg.route)
        remaining = path_length(p, np.array(self.route))
        to_goal = self.route[0] - p
        direction = unit(to_goal) if np.linalg.norm(to_goal) > 1e-4 else unit(self.goal - p + 1e-9)
        speed = float(
            np.clip(
                d.speed_base_m_s + d.speed_gain_per_s * remaining, d.speed_min_m_s, self.cfg.push_speed_m_s
            )
        )
        return PushIntent(direction=direction, speed_m_s=speed, progress_m=remaining)
