"""Planar geometry of the experts: boxes, distances, overlap, angles (analytic oracles)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp.sim.geometry import (
    Box,
    angle_diff_mod_pi,
    box_gap,
    boxes_overlap,
    min_clearance,
    ray_box_exit,
    segment_clear,
    unit,
)


def test_signed_distance_inside_outside_and_rotated():
    b = Box(0.1, -0.2, math.pi / 2, 0.06, 0.015)  # long axis along world y
    assert b.signed_distance(np.array([0.1, -0.2])) == pytest.approx(-0.015)
    assert b.signed_distance(np.array([0.1 + 0.05, -0.2])) == pytest.approx(0.035)  # across the short side
    assert b.signed_distance(np.array([0.1, -0.2 + 0.10])) == pytest.approx(0.04)  # beyond the end
    corner = b.to_world(np.array([0.06, 0.015]))
    assert b.signed_distance(corner + np.array([0.003, 0.004]) @ b.axes) == pytest.approx(0.005)


def test_local_world_round_trip():
    b = Box(0.3, 0.1, 0.7, 0.06, 0.015)
    p = np.array([[0.31, 0.05], [0.2, 0.2]])
    assert np.allclose(b.to_world(b.to_local(p)), p)


def test_box_gap_and_overlap():
    a = Box(0.0, 0.0, 0.0, 0.06, 0.015)
    assert box_gap(a, Box(0.0, 0.04, 0.0, 0.06, 0.015)) == pytest.approx(0.01)  # side by side
    assert box_gap(a, Box(0.0, 0.03, 0.0, 0.06, 0.015)) == 0.0  # touching
    cross = Box(0.0, 0.0, math.pi / 2, 0.06, 0.015)  # a plus sign: no corner inside the other
    assert boxes_overlap(a, cross) and box_gap(a, cross) == 0.0
    far = Box(0.2, 0.0, 0.3, 0.06, 0.015)
    assert not boxes_overlap(a, far)
    assert box_gap(a, far) == pytest.approx(float(np.min(a.signed_distance(far.corners()))), abs=1e-9)


def test_angle_diff_mod_pi_symmetry():
    assert angle_diff_mod_pi(0.1, math.pi) == pytest.approx(0.1)
    assert angle_diff_mod_pi(math.pi / 2 - 0.05, -math.pi / 2 + 0.05) == pytest.approx(-0.1)
    for a, b in np.random.default_rng(0).uniform(-4, 4, (50, 2)):
        d = angle_diff_mod_pi(a, b)
        assert -math.pi / 2 <= d < math.pi / 2
        assert math.sin(a - (b + d)) == pytest.approx(0.0, abs=1e-9)  # b + d equals a mod pi


def test_ray_exit_and_segment_clear():
    b = Box(0.0, 0.0, 0.0, 0.06, 0.015)
    assert ray_box_exit(b, np.array([1.0, 0.0])) == pytest.approx(0.06)
    assert ray_box_exit(b, np.array([0.0, -1.0])) == pytest.approx(0.015)
    assert segment_clear(np.array([-0.1, 0.05]), np.array([0.1, 0.05]), [b], 0.03)
    assert not segment_clear(np.array([-0.1, 0.05]), np.array([0.1, 0.05]), [b], 0.04)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="half extents"):
        Box(0, 0, 0, -0.1, 0.01)
    with pytest.raises(ValueError, match="zero vector"):
        unit(np.zeros(2))


def test_min_clearance_is_the_nearest_box_signed_distance():
    rng = np.random.default_rng(3)
    for _ in range(200):
        boxes = [
            Box(*rng.uniform(-0.3, 0.3, 2), rng.uniform(-4, 4), *rng.uniform(0.01, 0.07, 2))
            for _ in range(int(rng.integers(1, 6)))
        ]
        pts = rng.uniform(-0.4, 0.4, (int(rng.integers(1, 30)), 2))
        oracle = np.min([b.signed_distance(pts) for b in boxes], axis=0)
        np.testing.assert_allclose(min_clearance(pts, boxes), oracle, rtol=1e-12, atol=1e-15)
    one = min_clearance(np.array([0.0, 0.0]), [Box(0.1, 0.0, 0.0, 0.05, 0.02)])
    assert one.shape == () and one == pytest.approx(0.05)
    assert np.isinf(min_clearance(np.zeros((3, 2)), [])).all()
