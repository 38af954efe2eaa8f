"""The grouping expert's costing of the ways in: a staging point fenced off by the target and a
neighbour (no clear route) or lying where the EE cannot get behind the block costs more than any
reachable one."""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.experts.grouping_scenes import grouping_expert
from upp.sim.experts.approach import APPROACHES, Approach, WayIns
from upp.sim.experts.config import ApproachConfig, RouteConfig
from upp.sim.experts.displacement import block_route, find_block_route

A, ROUTE = ApproachConfig(), RouteConfig()  # the defaults the experts run with

# The target lies along x across the middle of the (30 cm deep) workspace, a neighbour beside its
# +y side (in the way of its +y slot); the source is further out on +y. The -y side can only be
# reached through them.
FENCED = [[0.30, 0.0, 0.0], [0.30, 0.20, 0.0], [0.30, 0.05, 0.0]]


def test_a_fenced_off_staging_point_has_no_route_and_costs_more():
    for seed in range(3):
        expert, state = grouping_expert(FENCED, seed)
        staging = expert.ways.staging(state, Approach(-1.0))
        region = expert.workspace.shrunk(A.route_inset_m)
        rng = np.random.default_rng(seed)
        assert find_block_route(state, 1, staging, region, rng, ROUTE, [0, 2]) is None
        # displacement's variant goes straight through the target and its neighbour
        assert np.allclose(block_route(state, 1, staging, region, rng, ROUTE, [0, 2]), [staging])
        straight_m = float(np.linalg.norm(staging - state.object_poses[1, :2]))
        assert expert.ways.cost(state, Approach(-1.0)) >= A.no_route_cost_m + straight_m
        # the +y slot, its way in held by the neighbour, is still the better bet
        assert expert.ways.cost(state, Approach(-1.0)) > expert.ways.cost(state, Approach(1.0))
        assert expert.approach != Approach(-1.0)


def test_a_staging_point_the_ee_cannot_get_behind_costs_more():
    # The target lies along x near the workspace's x_min: beyond its -x end there is no room for
    # the block end-on plus the EE behind it; beyond its +x end there is.
    expert, state = grouping_expert([[0.22, 0.0, 0.0], [0.30, 0.15, 0.0]])
    for side in (1.0, -1.0):
        assert expert.ways.off_reach(state, Approach(side, -1.0))
        assert not expert.ways.off_reach(state, Approach(side, 1.0))
        staging = expert.ways.staging(state, Approach(side, -1.0))
        straight_m = float(np.linalg.norm(staging - state.object_poses[1, :2]))
        assert expert.ways.cost(state, Approach(side, -1.0)) >= A.off_reach_cost_m + straight_m
    assert expert.approach.end != -1.0


def test_an_end_approach_ranks_its_extra_cost_above_its_route():
    expert, state = grouping_expert([[0.30, 0.0, 0.0], [0.30, 0.15, 0.0]])
    for approach in APPROACHES:
        extra = A.end_cost_m if approach.end else 0.0
        expert.ways.rng = np.random.default_rng(1)  # (the same route search for both)
        cost = expert.ways.cost(state, approach)
        expert.ways.rng = np.random.default_rng(1)
        assert expert.ways.rank(state, approach) == pytest.approx(cost + extra)


def test_ways_in_refuse_a_block_grouped_with_itself():
    expert, _ = grouping_expert([[0.30, 0.0, 0.0], [0.30, 0.15, 0.0]])
    with pytest.raises(ValueError, match="source and target"):
        WayIns(expert.workspace, expert.footprint, 1, 1, 0.0, expert.rng, A, ROUTE)
