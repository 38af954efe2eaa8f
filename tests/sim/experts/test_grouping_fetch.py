"""Fetching the target and swapping roles: where the source's own pushes stall, the grouping
expert pushes the target to the source (a short fetch when the source already lies beside it,
aligned; a full swap of roles otherwise), since the grouping predicate asks only for the pair's
centres and yaws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.sim.experts.grouping_scenes import HALF, grouping_expert
from upp.sim.experts.config import FetchConfig, GroupingConfig, GroupingMode
from upp.sim.experts.contact import face_normal
from upp.sim.experts.fetch import fetch_push, pair_offsets
from upp.sim.geometry import Box

GAP_M = 0.004
BESIDE_M = 2 * HALF[1] + GAP_M  # centre distance of two blocks side by side


@pytest.mark.parametrize("yaw", [0.0, 0.6, -2.0])
def test_pair_offsets_are_the_source_centre_in_the_target_frame(yaw: float):
    target = Box(0.3, 0.0, yaw, *HALF)
    axes = target.axes
    source = Box(*(target.center + 0.05 * axes[0] - 0.02 * axes[1]), yaw + 0.1, *HALF)
    along, across = pair_offsets(target, source)
    assert along == pytest.approx(0.05, rel=1e-9) and across == pytest.approx(-0.02, rel=1e-9)


@pytest.mark.parametrize("yaw", [0.0, 0.9, math.pi - 0.3])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_source_beside_but_offset_along_gets_the_target_pushed_end_on_to_it(yaw: float, sign: float):
    target = Box(0.3, 0.0, yaw, *HALF)
    ax, ac = target.axes
    source = Box(*(target.center + sign * 0.045 * ax + BESIDE_M * ac), yaw + math.pi, *HALF)  # (mod pi)
    push = fetch_push(target, source, GAP_M, FetchConfig())
    assert push is not None
    assert np.allclose(push.direction, sign * ax) and push.distance_m == pytest.approx(0.045, rel=1e-6)
    # the face pushed is the end away from the source: pushing into it moves the target towards it
    assert np.allclose(-face_normal(target, push.face), push.direction)
    assert abs(push.turn_rad) < 1e-9
    # moved by the push, the pair is level and side by side
    after = target.center + push.direction * push.distance_m
    assert np.linalg.norm(source.center - after) == pytest.approx(BESIDE_M, rel=1e-6)


def test_a_source_further_out_brings_the_target_beside_it_not_onto_it():
    target = Box(0.3, 0.0, 0.0, *HALF)
    source = Box(0.31, 0.06, 0.05, *HALF)  # 2.6 cm gap between the long sides, 1 cm along
    push = fetch_push(target, source, GAP_M, FetchConfig())
    assert push is not None
    after = target.center + push.direction * push.distance_m
    assert np.allclose(source.center - after, [0.0, BESIDE_M], atol=1e-9)
    assert push.face == 3  # mostly across: the long side away from the source
    assert push.turn_rad == pytest.approx(0.05, rel=1e-9)  # onto the source's yaw
    # a source closer across than side by side is not pushed apart: only along
    close = Box(0.35, 0.025, 0.0, *HALF)
    push = fetch_push(target, close, GAP_M, FetchConfig())
    assert push is not None and np.allclose(push.direction, [1.0, 0.0]) and push.face == 2


def test_pairs_that_do_not_qualify_are_refused():
    cfg = FetchConfig()
    target = Box(0.3, 0.0, 0.0, *HALF)
    assert fetch_push(target, Box(0.34, 0.1, 0.0, *HALF), GAP_M, cfg) is None  # too far across
    assert fetch_push(target, Box(0.45, BESIDE_M, 0.0, *HALF), GAP_M, cfg) is None  # too far along
    assert fetch_push(target, Box(0.34, BESIDE_M, 0.4, *HALF), GAP_M, cfg) is None  # not aligned
    assert fetch_push(target, Box(0.302, BESIDE_M, 0.0, *HALF), GAP_M, cfg) is None  # already level
    source = Box(0.34, BESIDE_M, 0.0, *HALF)
    assert fetch_push(target, source, GAP_M, cfg) is not None
    assert fetch_push(target, source, GAP_M, cfg, reachable=lambda b, f: False) is None
    assert fetch_push(target, source, GAP_M, cfg, sweep_clear=lambda b: False) is None
    # the sweep is checked along the way: a block 2 cm on stops it
    seen: list[float] = []
    fetch_push(target, source, GAP_M, cfg, sweep_clear=lambda b: seen.append(b.x) or True)
    assert seen == pytest.approx([0.31, 0.32, 0.33, 0.34], rel=1e-9)


# The source lies beside the target, level with its +x end's half, aligned: only a push along the
# target's long axis is left. The EE is far off, so nothing is planned yet.
BESIDE_SCENE = [[0.28, 0.0, 0.0], [0.325, BESIDE_M, 0.0]]


def test_a_stalled_pair_beside_each_other_fetches_the_target():
    expert, state = grouping_expert(BESIDE_SCENE)
    assert expert.pushed == 1 and expert.mover == 1 and expert.anchor == 0
    # as if the source's pushes had stalled: the pair no closer for stall_ticks
    expert.best_pair_m, expert.pair_stall = 0.0, expert.cfg.grouping.fetch.stall_ticks
    intent = expert.intent(state)
    assert expert.mode == GroupingMode.FETCH and expert.pushed == 0
    assert np.allclose(intent.direction, [1.0, 0.0])  # the target, towards the source
    assert expert.stats.replans["fetch"] == 1
    # done (the pair level): the source is pushed again
    level = state.with_pose(0, 0.321, 0.0, 0.0)
    expert.intent(level)
    assert expert.mode != GroupingMode.FETCH and expert.pushed == 1


def test_no_fetch_before_the_stall():
    expert, state = grouping_expert(BESIDE_SCENE)
    expert.intent(state)
    assert expert.mode != GroupingMode.FETCH and expert.pushed == 1


def test_a_long_stall_swaps_the_roles_once():
    expert, state = grouping_expert([[0.22, -0.15, 0.0], [0.38, 0.15, 1.0]])
    g = expert.cfg.grouping
    expert.pair_stall = g.swap_stall_ticks
    expert.intent(state)
    assert (expert.mover, expert.anchor, expert.pushed) == (0, 1, 0)
    assert expert.stats.replans["swapped"] == 1 and expert.pair_stall <= 1
    expert.pair_stall = g.swap_stall_ticks
    expert.intent(state)
    assert (expert.mover, expert.anchor) == (0, 1)  # max_swaps = 1: no swap back
    never, _ = grouping_expert([[0.22, -0.15, 0.0], [0.38, 0.15, 1.0]])
    never.cfg = type(never.cfg)(grouping=GroupingConfig(max_swaps=0))
    never.pair_stall = g.swap_stall_ticks
    never.intent(state)
    assert never.mover == 1
