"""Goal predicates on hand-built states: true and false cases, mod-pi symmetry, failures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp.sim import GoalThresholds, ObjectState, TaskSpec, evaluate_goal, yaw_diff_mod_pi
from upp.sim.predicates import ERROR_KEYS, object_flags

TH = GoalThresholds()
BLOCK = (0.12, 0.03)


def state(*poses, tipped=None, off=None) -> ObjectState:
    p = np.array(poses, dtype=np.float64)
    n = len(p)
    return ObjectState(
        poses=p,
        tipped=np.zeros(n, bool) if tipped is None else np.array(tipped),
        off_table=np.zeros(n, bool) if off is None else np.array(off),
        footprints_m=np.tile(BLOCK, (n, 1)),
    )


def test_yaw_difference_is_symmetric_mod_pi():
    assert yaw_diff_mod_pi(0.0, math.pi) == pytest.approx(0.0, abs=1e-12)
    assert yaw_diff_mod_pi(0.1, math.pi - 0.1) == pytest.approx(0.2)
    assert yaw_diff_mod_pi(-3.0, 3.0) == pytest.approx(2 * math.pi - 6.0)  # across the wrap
    assert yaw_diff_mod_pi(0.0, math.pi / 2) == pytest.approx(math.pi / 2)
    assert yaw_diff_mod_pi(0.0, 3 * math.pi / 4) == pytest.approx(math.pi / 4)


def test_displacement():
    task = TaskSpec("displacement", 0, goal_xy_m=(0.30, 0.10))
    near = evaluate_goal(task, state((0.31, 0.11, 2.0), (0.1, 0.1, 0.0)), TH)
    assert near.success and near.errors["distance_m"] == pytest.approx(math.sqrt(2) * 0.01)
    far = evaluate_goal(task, state((0.30, 0.14, 0.0)), TH)
    assert not far.success and far.errors["distance_m"] == pytest.approx(0.04)


def test_grouping_distance_and_alignment_mod_pi():
    task = TaskSpec("grouping", 0, target_index=1)
    side_by_side = state((0.30, 0.0, 0.1), (0.30, 0.035, 0.1 + math.pi))  # antiparallel = aligned
    r = evaluate_goal(task, side_by_side, TH)
    assert r.success and r.errors["angle_diff_rad"] == pytest.approx(0.0, abs=1e-12)
    assert r.errors["pair_distance_m"] == pytest.approx(0.035)
    crossed = evaluate_goal(task, state((0.30, 0.0, 0.0), (0.30, 0.035, 0.5)), TH)
    assert not crossed.success and crossed.errors["angle_diff_rad"] == pytest.approx(0.5)
    apart = evaluate_goal(task, state((0.30, 0.0, 0.0), (0.30, 0.06, 0.0)), TH)
    assert not apart.success and apart.errors["pair_distance_m"] == pytest.approx(0.06)
    # theta near +pi and near -pi are the same orientation
    wrap = evaluate_goal(task, state((0.30, 0.0, math.pi - 0.05), (0.30, 0.035, -math.pi + 0.05)), TH)
    assert wrap.success and wrap.errors["angle_diff_rad"] == pytest.approx(0.1)


def test_singulation_clearance():
    task = TaskSpec("singulation", 1, direction_xy=(1.0, 0.0))
    cluster = state((0.30, 0.0, 0.0), (0.30, 0.031, 0.0), (0.30, 0.062, 0.0))
    r = evaluate_goal(task, cluster, TH)
    assert not r.success and r.errors["clearance_m"] == pytest.approx(0.031)
    assert r.errors["min_gap_m"] == pytest.approx(0.001, abs=1e-9)
    out = evaluate_goal(task, state((0.30, 0.0, 0.0), (0.42, 0.031, 0.0), (0.30, 0.062, 0.0)), TH)
    assert out.success and out.errors["clearance_m"] > TH.singulation_r_m
    alone = evaluate_goal(TaskSpec("singulation", 0, direction_xy=(0, 1)), state((0.3, 0.0, 0.0)), TH)
    assert alone.success and alone.errors["clearance_m"] == math.inf


def test_failures_override_success():
    task = TaskSpec("displacement", 0, goal_xy_m=(0.30, 0.10))
    tipped = evaluate_goal(task, state((0.30, 0.10, 0.0), (0.4, 0.0, 0.0), tipped=[False, True]), TH)
    assert not tipped.success and tipped.failure == "tipped"
    off = evaluate_goal(task, state((0.30, 0.10, 0.0), off=[True]), TH)
    assert not off.success and off.failure == "off_table"


def test_every_task_reports_all_its_errors():
    tasks = {
        "displacement": TaskSpec("displacement", 0, goal_xy_m=(0.3, 0.0)),
        "grouping": TaskSpec("grouping", 0, target_index=1),
        "singulation": TaskSpec("singulation", 0, direction_xy=(0.0, 1.0)),
    }
    for name, task in tasks.items():
        r = evaluate_goal(task, state((0.3, 0.0, 0.0), (0.3, 0.1, 0.0)), TH)
        assert tuple(r.errors) == ERROR_KEYS[name]


def test_object_flags_tipped_rolled_lifted_and_off_table():
    half = np.tile([0.06, 0.015, 0.015], (4, 1))
    flat = np.eye(3)
    rolled = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)  # quarter turn about the long axis
    c, s = math.cos(0.5), math.sin(0.5)
    pitched = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # long axis tilted 0.5 rad
    xpos = np.array([[0.3, 0.0, 0.015], [0.3, 0.1, 0.015], [0.3, -0.1, 0.05], [0.3, 0.0, 0.045]])
    xmat = np.stack([flat, rolled, pitched, flat])
    tipped, off = object_flags(xpos, xmat, half, (-0.05, 0.65), (-0.45, 0.45), TH)
    np.testing.assert_array_equal(tipped, [False, False, True, True])  # the last one rests on something
    assert not off.any()
    _, off = object_flags(
        np.array([[0.7, 0.0, 0.015]]), flat[None], half[:1], (-0.05, 0.65), (-0.45, 0.45), TH
    )
    assert off.all()
