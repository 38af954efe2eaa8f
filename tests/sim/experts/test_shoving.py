"""A grouping push that shoves another block off the workspace is broken off: pushed on, the
source shoved the target out of the pusher's reach and the episode was lost."""

from __future__ import annotations

import math

import numpy as np

from tests.sim.experts.grouping_scenes import CFG, HALF, grouping_expert
from upp.sim.experts import make_expert
from upp.sim.experts.config import EdgeGuardConfig, Phase, PushIntent
from upp.sim.experts.contact import Contact
from upp.sim.experts.contact_planning import ContactPlan
from upp.sim.experts.state import PlanarState

X_MAX = CFG.workspace_x_m[1]
SHOVE_M, SHOVE_EDGE_M = EdgeGuardConfig().shove_m, EdgeGuardConfig().shove_edge_m


def _moved(state: PlanarState, index: int, xy: tuple[float, float]) -> PlanarState:
    return state.with_pose(index, *xy, state.object_poses[index, 2])


def test_a_push_that_shoves_another_block_off_the_workspace_is_broken_off():
    # The source (1) pushes +x along y = 0.05 towards the target (0) near the +x edge.
    start_x = X_MAX - SHOVE_EDGE_M - 0.005
    expert, state = grouping_expert([[start_x, 0.0, 0.0], [start_x - 0.14, 0.05, 0.0]])
    expert._push_start_xy = state.object_poses[:, :2].copy()
    assert not expert._shoving_off(state)
    shoved = _moved(state, 0, (start_x + 2 * SHOVE_M, 0.0))  # 2 cm on, 2.5 cm from the edge
    assert expert._shoving_off(shoved)
    # Moved as far along the edge, inside the band but no nearer the edge: no reason either.
    edge_x = X_MAX - 0.5 * SHOVE_EDGE_M
    beside, beside_state = grouping_expert([[edge_x, 0.0, math.pi / 2], [edge_x - 0.05, -0.09, 0.0]])
    beside._push_start_xy = beside_state.object_poses[:, :2].copy()
    assert not beside._shoving_off(_moved(beside_state, 0, (edge_x, 2 * SHOVE_M)))
    assert beside._shoving_off(_moved(beside_state, 0, (edge_x + SHOVE_M, 2 * SHOVE_M)))
    # The same shove well inside the workspace, or the source itself at the edge, is no reason.
    inner, _ = grouping_expert([[0.30, 0.0, 0.0], [0.16, 0.05, 0.0]])
    inner._push_start_xy = np.array([[0.30, 0.0], [0.16, 0.05]])
    inner_state = PlanarState(
        np.array([[0.30 + 2 * SHOVE_M, 0.0, 0.0], [X_MAX - 0.01, 0.05, 0.0]]),
        np.tile(HALF, (2, 1)),
        np.array([0.17, 0.0]),
        0.0,
    )
    assert not inner._shoving_off(inner_state)
    # Under way, the push retreats and says why.
    expert.phase = Phase.PUSH
    box = shoved.box(1)
    expert.plan = ContactPlan(
        Contact(2, 0.0), [shoved.ee_xy_m], 0.0, np.array([box.x, box.y, box.theta]), 0.0
    )
    assert expert._push(shoved, PushIntent(np.array([1.0, 0.0]), 0.05, 0.1)) is None
    assert expert.phase == Phase.RETREAT and expert.stats.replans["shoving_off"] == 1


def test_only_grouping_guards_against_shoving():
    # (displacement and singulation were measured without the guard; singulation pushes through
    # its cluster by design)
    guards = {
        t: make_expert(t, CFG, rng=np.random.default_rng(0)).guards_shoving
        for t in ("grouping", "displacement", "singulation")
    }
    assert guards == {"grouping": True, "displacement": False, "singulation": False}
