"""The repositioning push: when the EE cannot reach the face that moves the block along its
transport axis (the block's end against the workspace edge), a short push on a reachable face
brings that face within reach, or where none does, a detour turns the block's long side to the
edge until its ends are within reach; and a block being turned is not slid on into the edge."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.sim.experts.grouping_scenes import HALF, grouping_expert
from upp.sim.experts.config import GroupingConfig, RepositionConfig
from upp.sim.experts.contact import face_normal
from upp.sim.experts.planner import Workspace
from upp.sim.experts.reposition import axis_directions, detour_yaw, plan_reposition, pushing_face
from upp.sim.geometry import Box

# The source lies diagonally near the workspace's x_max (0.45 m), its +x end towards the edge:
# moving it along its long axis away from the edge needs the face at that end, where the EE cannot
# get. The target lies well inside, towards x_min.
DIAGONAL_YAW_RAD = math.radians(45.0)
EDGE_SCENE = [[0.22, -0.10, DIAGONAL_YAW_RAD], [0.40, 0.0, DIAGONAL_YAW_RAD]]


def test_pushing_face_moves_the_block_along_its_axis():
    box = Box(0.3, 0.0, 0.7, *HALF)
    for axis, direction in enumerate(axis_directions(box)):
        assert np.allclose(-face_normal(box, pushing_face(axis)), direction)
    with pytest.raises(ValueError, match=r"axis must be 0\.\.3"):
        pushing_face(4)


def _reachable(expert, state):
    others = state.boxes(exclude=(1,))
    return lambda box, face: expert._face_reachable(box, face, others)


def test_a_push_frees_the_unreachable_face_at_the_edge():
    expert, state = grouping_expert(EDGE_SCENE)
    src = state.box(1)
    reachable = _reachable(expert, state)
    away = 2  # -x of the block: down-left, away from x_max; pushed on its +x end (at the edge)
    assert float(axis_directions(src)[away][0]) < 0
    assert not reachable(src, pushing_face(away))
    cfg = RepositionConfig()
    push = plan_reposition(src, away, reachable, lambda b: True, axis_directions(src)[away], cfg)
    assert push is not None
    assert push.axis != away and push.freed_axis == away
    assert float(push.direction[0]) < 0  # away from the edge
    after = src.center + push.direction * push.distance_m
    assert reachable(src.moved(after[0], after[1], src.theta), pushing_face(away))
    # nothing to stand on: no push
    assert plan_reposition(src, away, reachable, lambda b: False, push.direction, cfg) is None
    with pytest.raises(ValueError, match="unit"):
        plan_reposition(src, away, reachable, lambda b: True, np.zeros(2), cfg)


def test_transport_starts_a_repositioning_push_when_its_face_is_out_of_reach():
    for seed in range(3):
        expert, state = grouping_expert(EDGE_SCENE, seed)
        expert.mode = "transport"
        intent = expert.intent(state)
        assert expert.mode == "reposition"
        assert expert.stats.replans["reposition"] == 1
        assert float(intent.direction[0]) < 0  # away from the edge


def test_a_turn_sliding_into_the_edge_is_taken_from_the_other_side():
    # The block lies near x_min (0.15 m), 38 degrees off the target's yaw; turned from the side
    # that slides it towards -x, it would leave the EE no face to bring it back.
    g = GroupingConfig()
    x_m = 0.15 + g.approach.edge_margin_m + 0.5 * g.turn_edge_look_m
    expert, state = grouping_expert([[0.32, 0.0, math.pi / 2], [x_m, 0.0, 0.9]])
    src = state.box(1)
    expert.mode = "turn"
    expert.turn_sign = 1.0 if float(src.axes[1][0]) < 0 else -1.0  # sliding towards x_min
    intent = expert.intent(state)
    assert expert.stats.replans["turn_flipped"] == 1
    assert float(intent.direction[0]) > 0  # sliding inwards now


def test_no_second_repositioning_push_from_the_same_spot():
    # The transport carried the block back to where a repositioning push began: it is not
    # started again (the two would undo each other until the episode ran out); the block is
    # turned off the edge instead (a detour).
    expert, state = grouping_expert(EDGE_SCENE)
    expert.mode = "transport"
    expert.intent(state)
    expert.mode, expert.reposition = "transport", None
    expert.intent(state)
    assert expert.stats.replans["reposition"] == 1
    assert expert.stats.replans["detour"] == 1
    assert expert.mode == "turn"


WORKSPACE = Workspace(0.15, 0.45, -0.30, 0.30)


@pytest.mark.parametrize(
    ("x_m", "y_m", "yaw_rad", "normal_sign", "expected_rad"),
    [
        (0.41, 0.0, 0.0, 1.0, math.pi / 2),  # +x end past x_max: turned along y
        (0.19, 0.0, 0.3, -1.0, math.pi / 2),  # -x end past x_min
        (0.30, 0.27, math.pi / 2, 1.0, 0.0),  # +y end past y_max: turned along x
        (0.42, 0.28, math.pi / 4, 1.0, 3 * math.pi / 4),  # corner: a quarter turn
        (0.30, 0.0, 0.2, 1.0, 0.2 + math.pi / 2),  # (end inside: a quarter turn)
    ],
)
def test_detour_turns_the_long_side_to_the_edge_beyond_the_end(x_m, y_m, yaw_rad, normal_sign, expected_rad):
    box = Box(x_m, y_m, yaw_rad, *HALF)
    normal = normal_sign * box.axes[0]
    assert detour_yaw(box, normal, WORKSPACE, 0.03) == pytest.approx(expected_rad)


def test_detour_refuses_a_bad_reach():
    box = Box(0.41, 0.0, 0.0, *HALF)
    for bad in (-0.01, math.nan):
        with pytest.raises(ValueError, match="reach_m"):
            detour_yaw(box, box.axes[0], WORKSPACE, bad)


def _detour_started(seed: int = 0):
    expert, state = grouping_expert(EDGE_SCENE, seed)
    expert.mode = "transport"
    expert.intent(state)  # the repositioning push
    expert.mode, expert.reposition, expert.repositions = "transport", None, 4  # (none left)
    intent = expert.intent(state)
    return expert, state, intent


def test_a_block_whose_end_no_push_frees_is_turned_off_the_edge():
    expert, _, intent = _detour_started()
    assert expert.stats.replans["detour"] == 1
    assert expert.detour == pytest.approx(math.pi / 2)  # its +x end is past x_max
    assert expert.mode == "turn"
    assert intent.rotation_rad == pytest.approx(math.pi / 2 - DIAGONAL_YAW_RAD)
    assert intent.sides_only


def test_a_detour_holds_the_block_turned_until_its_ends_are_in_reach():
    expert, state, _ = _detour_started()
    # Turned, still at the edge: transported broadside at the detour's yaw, not turned back.
    at_edge = state.with_pose(1, 0.40, 0.0, math.pi / 2)
    intent = expert.intent(at_edge)
    assert expert.detour is not None and expert.mode == "transport"
    assert abs(intent.rotation_rad) < 1e-9
    # Brought in: the detour ends and the block is turned back to the target's yaw.
    inside = state.with_pose(1, 0.33, 0.0, math.pi / 2)
    intent = expert.intent(inside)
    assert expert.detour is None and expert.stats.replans["detour_done"] == 1
    assert expert.mode == "turn"
    assert intent.rotation_rad == pytest.approx(DIAGONAL_YAW_RAD - math.pi / 2)


def test_no_detour_for_an_end_a_neighbour_hides_or_past_the_limit():
    # The block's -x end is well inside the workspace, a neighbour hard against it: a detour
    # would not free it.
    expert, state = grouping_expert([[0.22, 0.10, 0.0], [0.30, -0.10, 0.0], [0.215, -0.10, 0.0]])
    src = state.box(1)
    assert expert._start_detour(state, src, 2) is None
    assert expert._start_detour(state, src.moved(0.41, -0.10, 0.0), 0) is not None  # (the edge)
    expert.detour, expert.detours = None, 2
    assert expert._start_detour(state, src.moved(0.41, -0.10, 0.0), 0) is None  # DETOUR_MAX
    assert expert.stats.replans["detour"] == 1
