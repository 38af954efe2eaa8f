"""Collision-free planar paths for the end effector (which rides below the blocks' top faces and so
must go around them, never over them).

A visibility graph over the corners of the obstacles inflated by the pusher's clearance gives the
shortest path among rectangles; Dijkstra searches it. Optional seeded per-node cost jitter makes
the expert choose either way around an obstacle when both are about equally short, as human
operators do, instead of always the same side.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from upp.sim.geometry import Box, min_clearance, segment_clear


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned rectangle the end effector must stay in (m, world frame)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def __post_init__(self) -> None:
        if not (self.x_min < self.x_max and self.y_min < self.y_max):
            raise ValueError(f"workspace bounds must satisfy min < max, got {self}")

    def contains(self, p: np.ndarray, margin_m: float = 0.0) -> bool:
        return bool(
            self.x_min + margin_m <= p[0] <= self.x_max - margin_m
            and self.y_min + margin_m <= p[1] <= self.y_max - margin_m
        )

    @property
    def center(self) -> np.ndarray:
        return np.array([0.5 * (self.x_min + self.x_max), 0.5 * (self.y_min + self.y_max)])

    def shrunk(self, margin_m: float) -> Workspace:
        """The workspace with every side moved inwards by ``margin_m``."""
        return Workspace(
            self.x_min + margin_m, self.x_max - margin_m, self.y_min + margin_m, self.y_max - margin_m
        )

    def clip(self, p: np.ndarray, margin_m: float = 0.0) -> np.ndarray:
        return np.array(
            [
                np.clip(p[0], self.x_min + margin_m, self.x_max - margin_m),
                np.clip(p[1], self.y_min + margin_m, self.y_max - margin_m),
            ]
        )


class NoPathError(RuntimeError):
    """No collision-free path exists between the requested points."""


def _escape(p: np.ndarray, obstacles: list[Box], clearance_m: float) -> np.ndarray | None:
    """A point near ``p`` with the required clearance, moving along the clearance gradient; None when
    ``p`` already has it."""
    if min_clearance(p, obstacles) >= clearance_m:
        return None
    q = p.copy()
    h = 1e-4
    for _ in range(8):
        c = float(min_clearance(q, obstacles))
        if c >= clearance_m:
            return q
        grad = np.array(
            [
                float(min_clearance(q + [h, 0.0], obstacles)) - c,
                float(min_clearance(q + [0.0, h], obstacles)) - c,
            ]
        )
        n = np.linalg.norm(grad)
        if n < 1e-12:
            grad, n = np.array([1.0, 0.0]), 1.0
        q = q + grad / n * (clearance_m - c + 0.003)
    return q if min_clearance(q, obstacles) >= clearance_m else None


def plan_path(
    start: np.ndarray,
    goal: np.ndarray,
    obstacles: list[Box],
    clearance_m: float,
    workspace: Workspace,
    rng: np.random.Generator | None = None,
    jitter: float = 0.25,
) -> np.ndarray:
    """Waypoints (K, 2) from ``start`` (excluded) to ``goal`` (included, last) that keep
    ``clearance_m`` from every obstacle and stay inside ``workspace``.

    A start inside the clearance zone (the pusher just left a contact) is first backed out along the
    clearance gradient. Raises :class:`NoPathError` when the goal itself violates the clearance or no
    path exists.
    """
    start = np.asarray(start, dtype=np.float64).reshape(2)
    goal = np.asarray(goal, dtype=np.float64).reshape(2)
    if clearance_m < 0:
        raise ValueError(f"clearance_m must be >= 0, got {clearance_m}")
    if min_clearance(goal, obstacles) < clearance_m:
        raise NoPathError(f"goal {goal.tolist()} is closer than {clearance_m} m to an obstacle")
    prefix: list[np.ndarray] = []
    escaped = _escape(start, obstacles, clearance_m)
    if escaped is not None:
        prefix.append(escaped)
        start = escaped
    if segment_clear(start, goal, obstacles, clearance_m):
        return np.array([*prefix, goal])

    nodes = [start, goal]
    for b in obstacles:
        for c in b.inflated(clearance_m + 0.003).corners():
            c = workspace.clip(c)  # a corner beyond the workspace edge: squeeze along the edge
            if min_clearance(c, obstacles) >= clearance_m:
                nodes.append(c)
    pts = np.array(nodes)
    n = len(pts)
    node_cost = np.zeros(n)
    if rng is not None and jitter > 0:
        node_cost[2:] = rng.uniform(0.0, jitter, size=n - 2)

    dist = np.full(n, np.inf)
    prev = np.full(n, -1)
    dist[0] = 0.0
    heap = [(0.0, 0)]
    done = np.zeros(n, dtype=bool)
    while heap:
        d, i = heapq.heappop(heap)
        if done[i]:
            continue
        done[i] = True
        if i == 1:
            break
        for j in range(n):
            if done[j] or j == i:
                continue
            length = float(np.linalg.norm(pts[j] - pts[i]))
            cand = d + length * (1.0 + node_cost[j])
            if cand < dist[j] and segment_clear(pts[i], pts[j], obstacles, clearance_m):
                dist[j] = cand
                prev[j] = i
                heapq.heappush(heap, (cand, j))
    if not np.isfinite(dist[1]):
        raise NoPathError(f"no path from {start.tolist()} to {goal.tolist()} with clearance {clearance_m} m")
    path = []
    i = 1
    while i != 0:
        path.append(pts[i])
        i = int(prev[i])
    return np.array([*prefix, *reversed(path)])


def path_length(start: np.ndarray, waypoints: np.ndarray) -> float:
    """Length (m) of the polyline start -> waypoints."""
    pts = np.vstack([np.asarray(start).reshape(1, 2), waypoints])
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
