"""SmoothTracker: bounded speed and acceleration, reaches and stops at a target."""

from __future__ import annotations

import numpy as np
import pytest

from upp.sim.experts.motion import MotionLimits, SmoothTracker


def _run(tracker: SmoothTracker, target: np.ndarray, steps: int, yaw: float = 0.0) -> np.ndarray:
    return np.array([tracker.step(target, yaw)[0] for _ in range(steps)])


def test_reaches_target_within_limits():
    lim = MotionLimits(max_speed_m_s=0.1, max_accel_m_s2=0.4, dt_s=0.1)
    tr = SmoothTracker(lim, np.zeros(2), 0.0)
    path = np.vstack([np.zeros((1, 2)), _run(tr, np.array([0.3, 0.1]), 60)])
    vel = np.diff(path, axis=0) / lim.dt_s
    acc = np.diff(np.vstack([np.zeros((1, 2)), vel]), axis=0) / lim.dt_s
    assert np.linalg.norm(vel, axis=1).max() <= 0.1 + 1e-9
    assert np.linalg.norm(acc, axis=1).max() <= 0.4 + 1e-9
    assert np.allclose(path[-1], [0.3, 0.1], atol=1e-3)
    assert tr.speed_m_s < 1e-3  # it stops there
    # straight line: no overshoot past the target along the motion direction
    d = np.array([0.3, 0.1]) / np.linalg.norm([0.3, 0.1])
    assert (path @ d).max() <= np.linalg.norm([0.3, 0.1]) + 1e-3


def test_yaw_takes_short_way_and_speed_cap():
    lim = MotionLimits(max_yaw_rate_rad_s=1.0, max_yaw_accel_rad_s2=4.0, dt_s=0.1)
    tr = SmoothTracker(lim, np.zeros(2), 3.0)
    yaws = [tr.step(np.zeros(2), -3.0)[1] for _ in range(30)]
    assert yaws[-1] == pytest.approx(2 * np.pi - 3.0, abs=2e-3)  # +0.28 rad through pi, not -6 rad
    assert np.abs(np.diff([3.0, *yaws])).max() <= 0.1 + 1e-9
    tr2 = SmoothTracker(MotionLimits(), np.zeros(2), 0.0)
    for _ in range(30):
        tr2.step(np.array([1.0, 0.0]), 0.0, max_speed_m_s=0.03)
    assert tr2.speed_m_s == pytest.approx(0.03)


def test_bad_limits_raise():
    with pytest.raises(ValueError, match="max_speed_m_s"):
        MotionLimits(max_speed_m_s=0.0)
    with pytest.raises(ValueError, match="finite"):
        SmoothTracker(MotionLimits(), np.array([np.nan, 0.0]), 0.0)
