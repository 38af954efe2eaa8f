"""Visibility-graph paths around blocks: clear, inside the workspace, either side when seeded."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from upp.sim.experts.planner import NoPathError, Workspace, path_length, plan_path
from upp.sim.geometry import Box, min_clearance, segment_points

WS = Workspace(0.0, 0.6, -0.3, 0.3)


def _polyline_clearance(start, wps, boxes):
    pts = np.vstack([start, wps])
    return min(float(min_clearance(segment_points(a, b), boxes).min()) for a, b in itertools.pairwise(pts))


def test_straight_when_free_and_detour_when_blocked():
    wall = Box(0.3, 0.0, np.pi / 2, 0.06, 0.015)  # across the straight line
    start, goal = np.array([0.15, 0.0]), np.array([0.45, 0.0])
    assert np.allclose(plan_path(start, goal, [], 0.02, WS), [goal])
    path = plan_path(start, goal, [wall], 0.025, WS)
    assert np.allclose(path[-1], goal)
    assert _polyline_clearance(start, path, [wall]) >= 0.025 - 1e-6
    # the detour is barely longer than going round the wall's end
    assert path_length(start, path) < 0.30 + 0.2


def test_seeded_jitter_gives_both_sides():
    wall = Box(0.3, 0.0, np.pi / 2, 0.06, 0.015)
    start, goal = np.array([0.15, 0.0]), np.array([0.45, 0.0])
    sides = {
        np.sign(plan_path(start, goal, [wall], 0.025, WS, np.random.default_rng(s))[0][1]) for s in range(20)
    }
    assert sides == {-1.0, 1.0}


def test_start_in_contact_escapes_and_blocked_goal_raises():
    b = Box(0.3, 0.0, 0.0, 0.06, 0.015)
    start = np.array([0.3, 0.02])  # 5 mm off the long side
    path = plan_path(start, np.array([0.3, 0.1]), [b], 0.02, WS)
    assert min_clearance(path[0], [b]) >= 0.02
    with pytest.raises(NoPathError):
        plan_path(np.array([0.1, 0.0]), np.array([0.3, 0.02]), [b], 0.02, WS)


def test_no_path_when_enclosed():
    walls = [
        Box(0.3, 0.1, 0, 0.1, 0.01),
        Box(0.3, -0.1, 0, 0.1, 0.01),
        Box(0.2, 0, np.pi / 2, 0.1, 0.01),
        Box(0.4, 0, np.pi / 2, 0.1, 0.01),
    ]
    with pytest.raises(NoPathError):
        plan_path(np.array([0.3, 0.0]), np.array([0.55, 0.25]), walls, 0.02, WS)
