"""The control-rate timeline of ``upp.data.resample``: steps, nearest images, interpolated poses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp import keys
from upp.data.resample import control_timeline, interpolate


def test_10_fps_is_the_identity():
    tl = control_timeline(np.array([0, 5]), np.array([5, 3]), fps=10)
    assert tl.identity
    np.testing.assert_array_equal(tl.image_rows, np.arange(8))
    np.testing.assert_array_equal(tl.obs_pos, np.arange(8))
    np.testing.assert_array_equal(tl.action_pos, np.arange(8))
    np.testing.assert_array_equal(tl.starts, [0, 5])


def test_15_fps_steps_fall_between_frames():
    """15 fps: control step k sits at source frame 1.5 k; images take the nearer frame (half up),
    actions are read 1/10 - 1/15 s later (source frame 1.5 k + 0.5), the last one held."""
    tl = control_timeline(np.array([0, 10]), np.array([10, 4]), fps=15)
    np.testing.assert_array_equal(tl.lengths, [7, 3])  # 0.6 s -> 7 steps, 0.2 s -> 3 steps
    np.testing.assert_allclose(tl.time_s[:7], np.arange(7) / 10)
    np.testing.assert_allclose(tl.obs_pos[:7], 1.5 * np.arange(7))
    np.testing.assert_array_equal(tl.image_rows, [0, 2, 3, 5, 6, 8, 9, 10, 12, 13])
    np.testing.assert_allclose(tl.action_pos[:7], [0.5, 2.0, 3.5, 5.0, 6.5, 8.0, 9.0])
    np.testing.assert_allclose(tl.action_pos[7:], [10.5, 12.0, 13.0])
    np.testing.assert_array_equal(tl.source_last_rows, [9, 13])


def test_slower_recordings_are_refused_naming_both_rates():
    with pytest.raises(ValueError, match=r"recorded at 5 fps, below the policy's 10 Hz control rate"):
        control_timeline(np.array([0]), np.array([4]), fps=5)


def _pose(x: float, yaw: float) -> list[float]:
    return [x, 2 * x, 0.01, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def test_poses_interpolate_positions_linearly_and_rotations_on_the_short_arc():
    values = np.array([_pose(0.0, 0.2), _pose(1.0, 0.6), _pose(2.0, -3.0)], np.float32)
    out = interpolate(values, np.array([0.0, 0.5, 1.0, 1.25]), "pose")
    np.testing.assert_array_equal(out[[0, 2]], values[[0, 1]])  # whole rows: exact
    np.testing.assert_allclose(out[1], _pose(0.5, 0.4), rtol=1e-5, atol=1e-6)
    # 0.6 -> -3.0 rad the short way round (through pi), not back through 0: a quarter of 2.68 rad
    yaw = 2 * math.atan2(out[3, 6], out[3, 3])
    short = 0.6 + 0.25 * ((-3.0 - 0.6) + 2 * math.pi)
    assert math.remainder(yaw - short, 2 * math.pi) == pytest.approx(0.0, abs=1e-5)
    assert np.linalg.norm(out[:, 3:], axis=1) == pytest.approx(np.ones(4), rel=1e-6)


def test_object_poses_interpolate_angles_on_the_short_arc_and_keep_presence_flags():
    a = np.zeros(keys.ENV_STATE_DIM, np.float32)
    b = a.copy()
    a[:4] = [0.1, 0.2, 3.0, 1.0]
    b[:4] = [0.3, 0.0, -3.0, 1.0]
    b[4:8] = [0.5, 0.5, 0.0, 1.0]  # an object that appears in the second frame
    out = interpolate(np.stack([a, b]), np.array([0.25, 0.75]), "objects")
    np.testing.assert_allclose(out[:, :2], [[0.15, 0.15], [0.25, 0.05]], rtol=1e-5)
    turn = -6.0 + 2 * math.pi  # 3 -> -3 rad is 0.28 rad counter-clockwise
    np.testing.assert_allclose(out[:, 2], [3.0 + 0.25 * turn, 3.0 + 0.75 * turn], rtol=1e-5)
    np.testing.assert_array_equal(out[:, 7], [0.0, 1.0])


def test_unknown_interpolation_kinds_are_refused():
    with pytest.raises(ValueError, match=r"kind must be one of \['pose', 'objects', 'linear'\], got 'cubic'"):
        interpolate(np.zeros((2, 3)), np.array([0.5]), "cubic")
