"""Edge traps: a push that would leave the EE no face to bring a block back from the workspace
edge is refused (by the skills that ask for it), and the grouping expert's way into the slot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp.sim.config import EnvConfig
from upp.sim.experts import make_expert
from upp.sim.experts.approach import Approach
from upp.sim.experts.config import ApproachConfig
from upp.sim.experts.state import PlanarState
from upp.sim.spec import TaskSpec

HALF = (0.06, 0.015)  # a 120 x 30 mm block
CFG = EnvConfig()  # workspace x 0.15-0.45 m, y -0.30-0.30 m
X_MAX = CFG.workspace_x_m[1]


def _expert(task: str):
    return make_expert(task, CFG, rng=np.random.default_rng(0))


def _box(x: float, y: float, theta: float):
    return PlanarState(np.array([[x, y, theta]]), np.array([HALF]), np.array([0.2, 0.0]), 0.0).box(0)


def test_a_block_end_on_to_the_edge_is_not_pushed_further_out():
    expert = _expert("grouping")
    # Long axis across the +x edge, 4 cm from it: the face that pushes it back (its +x end) has
    # its contact 7.6 cm out, beyond the edge, so no push may take it further out.
    box = _box(X_MAX - 0.04, 0.0, 0.0)
    assert not expert._recoverable(box)
    assert expert._traps(box, np.array([1.0, 0.0]))
    assert expert._traps(box, np.array([math.cos(0.5), math.sin(0.5)]))  # obliquely out
    assert not expert._traps(box, np.array([-1.0, 0.0]))  # back in
    assert not expert._traps(box, np.array([0.0, 1.0]))  # along the edge


def test_a_block_broadside_to_the_edge_may_come_closer_until_its_outer_side_is_out_of_reach():
    expert = _expert("grouping")
    out = np.array([1.0, 0.0])
    roomy = _box(X_MAX - 0.05, 0.0, math.pi / 2)  # the outer side's contact stays reachable
    assert expert._recoverable(roomy) and not expert._traps(roomy, out)
    tight = _box(X_MAX - 0.035, 0.0, math.pi / 2)  # 1 cm further out it is not
    assert not expert._traps(tight, -out) and expert._traps(tight, out)


def test_no_guard_away_from_the_edges_or_for_skills_with_goals_near_them():
    centre = _box(0.3, 0.0, 0.0)
    assert not _expert("grouping")._traps(centre, np.array([1.0, 0.0]))
    edge = _box(X_MAX - 0.04, 0.0, 0.0)
    for task in ("displacement", "singulation"):
        assert not _expert(task)._traps(edge, np.array([1.0, 0.0]))


def _grouping_state(poses: list[list[float]]) -> PlanarState:
    poses_arr = np.array(poses)
    return PlanarState(poses_arr, np.tile(HALF, (len(poses_arr), 1)), np.array([0.17, 0.0]), 0.0)


def test_grouping_comes_in_from_the_side_when_its_way_in_is_clear():
    state = _grouping_state([[0.30, 0.0, 0.0], [0.30, -0.15, 0.4]])  # target, source
    for seed in range(4):
        expert = make_expert("grouping", CFG, rng=np.random.default_rng(seed))
        expert.reset(state, TaskSpec("grouping", 1, target_index=0))
        assert expert.approach.end == 0.0  # beside the target, in along the side's normal
        assert not expert.ways.crowded(state, expert.approach)


def test_grouping_slides_in_along_the_target_when_both_sides_are_shut():
    # The target lies along y near the +x edge (its +x side's staging point is off the
    # workspace); a third block sits in front of its -x side.
    state = _grouping_state([[0.40, 0.0, math.pi / 2], [0.25, -0.20, 0.0], [0.31, 0.0, math.pi / 2]])
    expert = make_expert("grouping", CFG, rng=np.random.default_rng(0))
    expert.reset(state, TaskSpec("grouping", 1, target_index=0))
    assert all(expert.ways.crowded(state, Approach(side)) for side in (1.0, -1.0))
    assert expert.approach.end != 0.0 and not expert.ways.crowded(state, expert.approach)
    way_out = expert.approach.direction(state.box(0))
    assert abs(float(way_out @ state.box(0).axes[0])) == pytest.approx(1.0)  # along the target


def test_grouping_press_never_pushes_away_from_the_target():
    state = _grouping_state([[0.30, 0.0, 0.0], [0.30, -0.15, 0.4]])
    expert = make_expert("grouping", CFG, rng=np.random.default_rng(0))
    expert.reset(state, TaskSpec("grouping", 1, target_index=0))
    tgt = state.box(0)
    goal, way_out = expert.ways.slot(state, expert.approach)
    turn = math.radians(20.0)  # still turned: aimed 2 cm short of the slot
    src = tgt.moved(*(goal + way_out * 0.01), tgt.theta - turn)  # already closer than that
    intent = expert._press(src, goal, way_out, 0.01, 0.0, turn)
    assert float(intent.direction @ -way_out) > 0.99 and intent.sides_only
    far = tgt.moved(*(goal + way_out * 0.05), tgt.theta - turn)
    assert float(expert._press(far, goal, way_out, 0.05, 0.0, turn).progress_m) == pytest.approx(
        0.05 - HALF[0] * math.sin(turn) + 0.05 * turn
    )


def test_grouping_end_approach_is_crowded_where_the_ee_cannot_stand_behind_the_block():
    # The target lies along x in the middle: each end approach's staging point (10 cm beyond the
    # slot) is inside the workspace, but the block end-on there reaches 6 cm further out, and the
    # EE behind it would stand past the x edge.
    state = _grouping_state([[0.30, 0.0, 0.0], [0.30, -0.15, 0.0]])
    expert = make_expert("grouping", CFG, rng=np.random.default_rng(0))
    expert.reset(state, TaskSpec("grouping", 1, target_index=0))
    inner = expert.workspace.shrunk(ApproachConfig().edge_margin_m)
    for end in (1.0, -1.0):
        approach = Approach(1.0, end)
        assert inner.contains(expert.ways.staging(state, approach))
        assert expert.ways.crowded(state, approach)
    # Moved 6 cm towards -x, its +x end leaves room behind the block.
    near = _grouping_state([[0.24, 0.0, 0.0], [0.24, -0.15, 0.0]])
    assert not expert.ways.crowded(near, Approach(1.0, 1.0))


def test_a_tick_with_no_feasible_contact_plans_once_and_holds(monkeypatch):
    # Nothing feasible (every planner says no): the expert holds still, and tries each planner
    # once per tick; the phase loop hands over between phases, it does not retry one on the same state.
    state = _grouping_state([[0.30, 0.0, 0.0], [0.30, -0.15, 0.4]])
    expert = make_expert("grouping", CFG, rng=np.random.default_rng(0))
    expert.reset(state, TaskSpec("grouping", 1, target_index=0))
    calls = {"contact": 0, "recovery": 0}

    def no_contact(*args, **kwargs):
        calls["contact"] += 1

    def no_recovery(*args, **kwargs):
        calls["recovery"] += 1

    monkeypatch.setattr(expert, "_plan_contact", no_contact)
    monkeypatch.setattr(expert, "_plan_recovery", no_recovery)
    before = expert.tracker.xy.copy()
    action = expert.act(state)
    np.testing.assert_allclose(action[:2], before)
    assert expert.stats.plan_failures == 1
    assert calls["contact"] <= 3 and calls["recovery"] <= 2  # one approach: intent, alternative, unguarded
