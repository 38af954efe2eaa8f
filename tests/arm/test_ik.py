"""IK round trips, limits, the per-tick step limit and the failure flag."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp.arm import ik
from upp.arm import kinematics as k

Z_BASE = 0.008 - k.SIM_BASE_POS_M[2]  # the push height in the simulated arm's base frame


def test_round_trip_over_the_workspace_with_tool_down():
    rng = np.random.default_rng(1)
    for _ in range(40):
        target = np.array([rng.uniform(0.15, 0.45), rng.uniform(-0.3, 0.3), Z_BASE])
        yaw = rng.uniform(-math.pi, math.pi)
        res = ik.solve(target, yaw, k.Q_SIM_HOME, max_joint_step_rad=None)
        assert res.ok, (target, yaw, res)
        pos, rot = k.forward(res.q)
        assert np.linalg.norm(pos - target) < 1e-4 and res.pos_err_m < 1e-4
        angle = np.linalg.norm(ik.rotation_error(k.tool_down_rotation(yaw), rot))
        assert angle < 1e-3 and res.rot_err_rad < 1e-3
        assert np.all(res.q >= k.JOINT_LOWER_RAD) and np.all(res.q <= k.JOINT_UPPER_RAD)


def test_joint_limits_hold_even_where_the_free_solution_needs_more():
    # Near the base on the table (z = 0.008 in the base frame) the push branch needs joint3 past
    # its 150 degree stop: the solver stays within the limit and reports the failure.
    res = ik.solve(np.array([0.18, -0.05, 0.008]), 0.0, k.Q_PUSH_START, max_joint_step_rad=None)
    assert not res.ok and res.reason == "not_converged"
    assert np.array_equal(res.q, k.Q_PUSH_START)  # a failed solve returns the seed: the caller holds


def test_the_per_tick_step_limit_refuses_large_jumps():
    start = ik.solve(np.array([0.30, 0.0, Z_BASE]), 0.0, k.Q_SIM_HOME, max_joint_step_rad=None)
    near = ik.solve(np.array([0.31, 0.0, Z_BASE]), 0.05, start.q)  # the config's pi/10 per tick
    assert near.ok and np.max(np.abs(near.q - start.q)) <= math.pi / 10
    far = ik.solve(np.array([0.30, 0.0, Z_BASE]), 2.5, start.q)  # yaw 2.5 rad in one tick
    assert not far.ok and far.reason == "joint_step" and np.array_equal(far.q, start.q)
    assert ik.solve(np.array([0.30, 0.0, Z_BASE]), 2.5, start.q, max_joint_step_rad=None).ok


@pytest.mark.parametrize("target", [(1.0, 0.0, 0.1), (0.6, 0.5, 0.0), (0.0, 0.0, 1.2)])
def test_unreachable_targets_are_flagged(target):
    res = ik.solve(np.array(target), 0.0, k.Q_SIM_HOME, max_joint_step_rad=None)
    assert not res.ok and res.reason == "not_converged" and res.pos_err_m > 1e-3


def test_bad_input_is_refused_with_its_value():
    with pytest.raises(ValueError, match="target_pos"):
        ik.solve(np.array([np.nan, 0, 0]), 0.0, k.Q_SIM_HOME)
    with pytest.raises(ValueError, match="yaw"):
        ik.solve(np.array([0.3, 0, 0.1]), math.inf, k.Q_SIM_HOME)
    with pytest.raises(ValueError, match="max_iters"):
        ik.IKConfig(max_iters=0)
