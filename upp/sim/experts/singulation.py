"""Singulation expert: push the prompted block along the prompted direction until it is clear of
the cluster (the sim's predicate: every other centre more than ``singulation_r_m`` away).

In a touching cluster the face behind the block may be blocked by a neighbour; the expert then
prefers another face that still pushes roughly along the direction, and only if nothing else is
reachable does it accept touching a neighbour (as singulation sometimes requires).
"""

from __future__ import annotations

import numpy as np

from upp.sim.experts.base import PushingExpert
from upp.sim.experts.config import PushIntent
from upp.sim.experts.state import PlanarState
from upp.sim.geometry import box_gap, unit


class SingulationExpert(PushingExpert):
    """Push the source block along ``task.direction_xy`` until it is isolated."""

    task_name = "singulation"
    guards_edges = False
    """Its end points may lie as little as the scene's reach margin (3 cm) inside the workspace."""

    def __init__(self, *args, clearance_r_m: float = 0.10, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if not clearance_r_m > 0:
            raise ValueError(f"clearance_r_m must be positive, got {clearance_r_m!r}")
        self.clearance_r_m = float(clearance_r_m)

    def may_touch_others(self) -> bool:
        return True

    def on_reset(self, state: PlanarState) -> None:
        assert self.task is not None and self.task.direction_xy is not None
        self.direction = np.asarray(self.task.direction_xy, dtype=np.float64)

    def intent(self, state: PlanarState) -> PushIntent:
        p = state.object_poses[self.source, :2]
        others = np.delete(state.object_poses[:, :2], self.source, axis=0)
        clearance = float(np.min(np.linalg.norm(others - p, axis=1))) if len(others) else np.inf
        c = self.cfg.singulation
        shortfall = max(self.clearance_r_m + c.clear_margin_m - clearance, 0.0)
        speed = float(
            np.clip(
                c.speed_base_m_s + c.speed_gain_per_s * shortfall, c.speed_min_m_s, self.cfg.push_speed_m_s
            )
        )
        return PushIntent(self._direction(state), speed, progress_m=shortfall)

    def _direction(self, state: PlanarState) -> np.ndarray:
        """The prompted direction, bent away from neighbours the block still touches (as an
        operator steers a block out of a stack rather than dragging its neighbour along)."""
        c = self.cfg.singulation
        src = state.box(self.source)
        away = np.zeros(2)
        for j, other in enumerate(state.boxes()):
            if j != self.source and box_gap(src, other) < c.touch_gap_m:
                offset = src.center - other.center
                away += offset / max(float(np.linalg.norm(offset)), 1e-6)
        if not np.any(away):
            return self.direction
        lateral = away - (away @ self.direction) * self.direction  # only bend, never reverse
        return unit(self.direction + c.neighbour_bend * lateral)
