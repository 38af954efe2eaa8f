"""Contacts on block faces and the pusher footprint: where the pads touch and which way a push turns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp.sim.config import GripperConfig
from upp.sim.experts.contact import (
    Contact,
    centre_line_offset,
    closest_equivalent_yaw,
    contact_point,
    ee_pose_at,
    face_normal,
    push_angle,
    torque_per_offset,
)
from upp.sim.experts.pusher import PusherFootprint
from upp.sim.geometry import Box, box_gap, cross2

FOOT = PusherFootprint.from_gripper(GripperConfig())


def test_footprint_matches_gripper():
    g = GripperConfig()
    assert FOOT.front_m == pytest.approx(g.finger_width_m / 2)
    assert 2 * FOOT.half_span_m == pytest.approx(g.span_m)
    pads = FOOT.pads(np.zeros(2), 0.0)
    assert {round(p.y, 4) for p in pads} == {round(FOOT.pad_offset_y_m, 4), round(-FOOT.pad_offset_y_m, 4)}


@pytest.mark.parametrize("theta", [0.0, 0.6, -2.0])
@pytest.mark.parametrize("face", [0, 1, 2, 3])
def test_ee_pose_touches_face_flat(theta, face):
    box = Box(0.3, 0.05, theta, 0.06, 0.015)
    xy, yaw = ee_pose_at(box, Contact(face, 0.004), FOOT)
    # pads touch the block (gap ~0) without overlapping it; on a long side the EE x axis points
    # into the face (both pads touch), on an end the y axis does (one finger, narrower than the end)
    assert FOOT.clearance(xy, yaw, [box]) == pytest.approx(0.0, abs=1e-6)
    into = yaw + (math.pi / 2 if face in (0, 2) else 0.0)
    assert np.array([math.cos(into), math.sin(into)]) @ face_normal(box, face) == pytest.approx(-1.0)
    touching = [p for p in FOOT.pads(xy, yaw) if box_gap(p, box) < 1e-6]
    assert len(touching) == (1 if face in (0, 2) else 2)
    xy_off, _ = ee_pose_at(box, Contact(face, 0.004), FOOT, standoff_m=0.02)
    assert FOOT.clearance(xy_off, yaw, [box]) == pytest.approx(0.02, abs=1e-6)


def test_centre_line_offset_points_through_centre():
    box = Box(0.3, 0.05, 0.4, 0.06, 0.015)
    for ang in np.linspace(-0.6, 0.6, 7):
        d = -face_normal(box, 1)
        d = np.array(
            [math.cos(ang) * d[0] - math.sin(ang) * d[1], math.sin(ang) * d[0] + math.cos(ang) * d[1]]
        )
        s = centre_line_offset(box, 1, d)
        c = contact_point(box, Contact(1, s))
        assert abs(cross2(box.center - c, d)) < 1e-9  # the push line passes through the centre
        assert push_angle(box, 1, d) == pytest.approx(abs(ang), abs=1e-9)


def test_torque_sign_matches_lever_arm():
    box = Box(0.0, 0.0, 0.0, 0.06, 0.015)
    d = np.array([0.0, -1.0])  # push the +y side towards -y
    s = 0.04
    r = contact_point(box, Contact(1, s)) - box.center
    assert np.sign(cross2(r, d)) == np.sign(s * torque_per_offset(box, 1, d))


def test_equivalent_yaw():
    assert closest_equivalent_yaw(3.0, 0.0) == pytest.approx(3.0 - math.pi)
    assert closest_equivalent_yaw(0.2, 0.1) == pytest.approx(0.2)
    with pytest.raises(ValueError, match="face"):
        Contact(4, 0.0)
