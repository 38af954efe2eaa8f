"""The grouping expert's choice of way in while it moves the block: an approach whose lane is
refused at its staging point is given up, and an approach the block already lies on is taken."""

from __future__ import annotations

import numpy as np

from tests.experts.grouping_scenes import HALF, grouping_expert
from upp.sim.experts.approach import GAP_M, STAGING_M, Approach
from upp.sim.experts.grouping import PRESS_OUT_M

SLOT_Y_M = 2 * HALF[1] + GAP_M  # the +y slot's centre beside a target at y = 0 along x


def test_an_approach_refused_at_its_staging_point_is_given_up():
    # The block stands at the +y side's staging point; a third block beyond its +x end pokes a
    # corner into the strip the block would sweep on its way into the slot.
    staging_y = SLOT_Y_M + STAGING_M
    poses = [[0.30, 0.0, 0.0], [0.30, staging_y, 0.0], [0.42, 0.07, 0.0]]
    for seed in range(3):
        expert, state = grouping_expert(poses, seed)
        expert.approach, expert.mode = Approach(1.0), "transport"
        assert not expert.ways.ready(state, state.box(1), Approach(1.0))[0]
        expert.intent(state)
        assert Approach(1.0) in expert.blocked
        assert expert.approach != Approach(1.0)
        assert expert.stats.replans["staging_blocked"] == 1


def test_a_block_already_on_another_way_in_takes_that_approach():
    # Aligned with the target, 4 cm out from its -y slot: chosen to come in from +y, the expert
    # would carry the block round the target; it takes the -y way in and presses it in.
    out_m = 0.04
    assert out_m < PRESS_OUT_M
    for seed in range(3):
        expert, state = grouping_expert([[0.30, 0.0, 0.0], [0.30, -(SLOT_Y_M + out_m), 0.0]], seed)
        expert.approach, expert.mode = Approach(1.0), "transport"
        intent = expert.intent(state)
        assert expert.approach == Approach(-1.0)
        assert expert.mode == "press"
        assert float(intent.direction @ np.array([0.0, 1.0])) > 0.9  # towards the target
        assert expert.stats.replans["approach_adopted"] == 1


def test_a_block_on_its_own_way_in_keeps_its_approach():
    expert, state = grouping_expert([[0.30, 0.0, 0.0], [0.30, SLOT_Y_M + 0.04, 0.0]])
    expert.approach, expert.mode = Approach(1.0), "transport"
    expert.intent(state)
    assert expert.approach == Approach(1.0) and expert.mode == "press"
    assert "approach_adopted" not in expert.stats.replans
