"""The grouping expert's choice of way in while it moves the block: an approach whose lane is
refused at its staging point is given up, and an approach the block already lies on is taken; a
block still turned on an end approach is pursued clear of the target's end (stepped sideways
onto its line before its leading end reaches the target's), and not pursued while its trailing
end is out of reach; a pursued block just outside its funnel is kept on its
way in for a while."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.sim.experts.grouping_scenes import HALF, grouping_expert
from upp.sim.experts.approach import Approach
from upp.sim.experts.config import GroupingConfig, GroupingMode
from upp.sim.experts.state import PlanarState

G = GroupingConfig()  # the defaults the experts run with
A = G.approach

SLOT_Y_M = 2 * HALF[1] + A.gap_m  # the +y slot's centre beside a target at y = 0 along x


def test_an_approach_refused_at_its_staging_point_is_given_up():
    # The block stands at the +y side's staging point; a third block beyond its +x end pokes a
    # corner into the strip the block would sweep on its way into the slot.
    staging_y = SLOT_Y_M + A.staging_m
    poses = [[0.30, 0.0, 0.0], [0.30, staging_y, 0.0], [0.42, 0.07, 0.0]]
    for seed in range(3):
        expert, state = grouping_expert(poses, seed)
        expert.approach, expert.mode = Approach(1.0), GroupingMode.TRANSPORT
        assert not expert.ways.ready(state, state.box(1), Approach(1.0))[0]
        expert.intent(state)
        assert Approach(1.0) in expert.blocked
        assert expert.approach != Approach(1.0)
        assert expert.stats.replans["staging_blocked"] == 1


def test_a_block_already_on_another_way_in_takes_that_approach():
    # Aligned with the target, 4 cm out from its -y slot: chosen to come in from +y, the expert
    # would carry the block round the target; it takes the -y way in and presses it in.
    out_m = 0.04
    assert out_m < G.press_out_m
    for seed in range(3):
        expert, state = grouping_expert([[0.30, 0.0, 0.0], [0.30, -(SLOT_Y_M + out_m), 0.0]], seed)
        expert.approach, expert.mode = Approach(1.0), GroupingMode.TRANSPORT
        intent = expert.intent(state)
        assert expert.approach == Approach(-1.0)
        assert expert.mode == GroupingMode.PRESS
        assert float(intent.direction @ np.array([0.0, 1.0])) > 0.9  # towards the target
        assert expert.stats.replans["approach_adopted"] == 1


def test_a_block_on_its_own_way_in_keeps_its_approach():
    expert, state = grouping_expert([[0.30, 0.0, 0.0], [0.30, SLOT_Y_M + 0.04, 0.0]])
    expert.approach, expert.mode = Approach(1.0), GroupingMode.TRANSPORT
    expert.intent(state)
    assert expert.approach == Approach(1.0) and expert.mode == GroupingMode.PRESS
    assert "approach_adopted" not in expert.stats.replans


def test_a_turned_block_on_an_end_approach_is_pursued_clear_of_the_target_end():
    # The block comes end-on from beyond the target's +x end, on the line beside its +y side
    # (12 cm out from the slot). Turned by 7 degrees its leading corner would reach past the
    # 4 mm gap and catch the target's end: the pursued line moves out (+y) by that reach beyond
    # the gap plus G.end_clear_m (at most G.end_shift_max_m, as for a block turned by 20 degrees); an
    # aligned block pursues the line itself. (The target towards x_min: the block's trailing
    # +x end, which pushes it in, must be within the EE's reach; 16 cm out, its leading end is
    # still 4 cm from the target's: no side-step yet.)
    out_m = 0.16
    for yaw_deg in (7.0, -7.0, 20.0, 0.0):
        yaw = math.radians(yaw_deg)
        expert, state = grouping_expert([[0.18, 0.0, 0.0], [0.18 + out_m, SLOT_Y_M, yaw]])
        expert.approach, expert.mode = Approach(1.0, 1.0), GroupingMode.TRANSPORT
        goal, way_out = expert.ways.slot(state, expert.approach)
        intent = expert.intent(state)
        assert expert.mode == GroupingMode.PURSUE
        reach_m = HALF[0] * abs(math.sin(yaw)) - HALF[1] * (1.0 - math.cos(yaw))
        shift_m = float(np.clip(reach_m - A.gap_m + G.end_clear_m, 0.0, G.end_shift_max_m))
        out_now = float((state.box(1).center - goal) @ way_out)
        expected = np.array([-(out_now - max(out_now - G.lookahead_m, 0.5 * G.press_out_m)), shift_m])
        assert np.allclose(intent.direction, expected / np.linalg.norm(expected), atol=1e-9)
        assert (shift_m > 0.005) == (yaw_deg != 0.0)
        assert (shift_m == G.end_shift_max_m) == (yaw_deg == 20.0)


@pytest.mark.parametrize("hidden_by", ["edge", "neighbour"])
def test_an_end_approach_whose_trailing_end_is_out_of_reach_is_not_pursued(hidden_by):
    # On the end approach's line, its trailing +x end (the only face that pushes it in) beyond
    # x_max or against a third block: the transport frees that end first (a repositioning push
    # or a detour), instead of the pursuit pushing it across the line from its long sides.
    target_x = 0.30 if hidden_by == "edge" else 0.22
    poses = [[target_x, 0.0, 0.0], [target_x + 0.12, SLOT_Y_M, 0.0]]
    if hidden_by == "neighbour":
        poses.append([target_x + 0.12 + HALF[0] + 0.004 + HALF[1], SLOT_Y_M, math.pi / 2])  # across
    expert, state = grouping_expert(poses)
    approach = Approach(1.0, 1.0)
    assert expert.ways.ready(state, state.box(1), approach)[0]  # on the line, its lane clear
    assert not expert._ready(state, state.box(1), approach)[0]
    expert.approach, expert.mode = approach, GroupingMode.TRANSPORT
    expert.intent(state)
    assert expert.mode not in (GroupingMode.PURSUE, GroupingMode.PRESS)
    # with the third block gone (or the scene moved in), the same block is pursued
    inner = [[0.22, 0.0, 0.0], [0.34, SLOT_Y_M, 0.0]]
    expert, state = grouping_expert(inner)
    assert expert._ready(state, state.box(1), approach)[0]


def test_a_pursued_block_just_outside_the_funnel_is_kept_on_its_way_in_for_a_while():
    # 10 cm out from the +y slot, 1 cm (give or take the slot's random shift) beyond the funnel.
    out_m = 0.10
    lateral_m = A.line_along_m + A.line_funnel * out_m + 0.5 * G.funnel_keep_m
    for seed in range(3):
        expert, state = grouping_expert([[0.30, 0.0, 0.0], [0.30 - lateral_m, SLOT_Y_M + out_m, 0.0]], seed)
        src = state.box(1)
        expert.approach = Approach(1.0)
        assert not expert.ways.ready(state, src, Approach(1.0))[0]
        assert expert.ways.ready(state, src, Approach(1.0), G.funnel_keep_m)[0]
        expert.mode = GroupingMode.TRANSPORT  # (a block not yet pursued is not let in)
        assert not expert._on_way_in(state, src)[0]
        expert.mode = GroupingMode.PURSUE
        kept = [expert._on_way_in(state, src)[0] for _ in range(G.funnel_keep_ticks + 5)]
        assert kept == [True] * G.funnel_keep_ticks + [False] * 5
        with pytest.raises(ValueError, match="slack_m"):
            expert.ways.ready(state, src, Approach(1.0), -0.01)


def _pursued_end_on(expert, state, lead_gap_m: float, off_m: float):
    """The intent for the block aligned on the end approach from beyond the +x end of the target
    (block 0, along x), its leading end ``lead_gap_m`` short of the target's, ``off_m`` off its
    line towards the target."""
    approach = Approach(1.0, 1.0)
    goal, _ = expert.ways.slot(state, approach)
    x_m = float(state.object_poses[0, 0]) + 2 * HALF[0] + lead_gap_m
    moved = state.with_pose(1, x_m, float(goal[1]) - off_m, 0.0)
    expert.approach, expert.mode = approach, GroupingMode.TRANSPORT
    return expert.intent(moved)


def test_an_end_on_block_offset_towards_the_target_steps_sideways_before_reaching_its_end():
    # End approach from beyond the target's +x end, beside its +y side: the block 8 mm off its
    # line towards the target, its leading end 1 cm short of the target's end, would shove the
    # target along; it is pushed sideways (+y) onto the line first. On its line, or with its
    # end still far from the target's, it is pursued along the line.
    offset_m = 0.008
    for seed in range(3):
        expert, state = grouping_expert([[0.19, 0.0, 0.0], [0.3, 0.3, 0.0]], seed)
        step = _pursued_end_on(expert, state, 0.01, offset_m)
        assert expert.mode == GroupingMode.PURSUE and step.sides_only
        assert np.allclose(step.direction, [0.0, 1.0])
        assert step.progress_m == pytest.approx(offset_m)
        assert expert.stats.replans["side_step"] == 1
        for lead_gap_m, off_m in ((0.01, 0.0), (0.05, offset_m)):
            along = _pursued_end_on(expert, state, lead_gap_m, off_m)
            assert expert.mode == GroupingMode.PURSUE and float(along.direction[0]) < -0.9
        assert expert.stats.replans["side_step"] == 1


def test_a_pursued_block_keeps_its_lane_within_the_margin():
    # A third block, end-on, 3 mm beside the strip the block sweeps into the +y slot (within the
    # lane's 5 mm margin): the way in is refused to a block arriving there, kept for one being
    # pursued.
    expert, state = grouping_expert([[0.25, 0.0, 0.0], [0.25, 0.3, 0.0]])
    goal, _ = expert.ways.slot(state, Approach(1.0))
    side_x = float(goal[0]) + HALF[0] + 0.003 + HALF[0]
    state = state.with_pose(1, float(goal[0]), float(goal[1]) + 0.05, 0.0)
    poses = np.vstack([state.object_poses, [side_x, float(goal[1]) + 0.025, 0.0]])
    state = PlanarState(poses, np.tile(HALF, (3, 1)), state.ee_xy_m, state.ee_yaw_rad)
    src = state.box(1)
    assert not expert.ways.ready(state, src, Approach(1.0))[0]
    assert expert.ways.ready(state, src, Approach(1.0), A.lane_margin_m)[0]
    assert not expert.ways.crowded(state, Approach(1.0))  # (the strip itself is clear)
