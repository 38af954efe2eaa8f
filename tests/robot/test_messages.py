"""ROS message dictionaries: what the backend builds, the server parses, and back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from upp.robot import messages
from upp.robot.omy import OMY_JOINTS


def test_joint_state_is_reordered_by_name_and_checked():
    msg = messages.joint_state(OMY_JOINTS[::-1], np.arange(7.0))
    q = messages.parse_joint_state(json.loads(json.dumps(msg)), OMY_JOINTS)
    np.testing.assert_array_equal(q, np.arange(7.0)[::-1])
    with pytest.raises(messages.MessageError, match="lacks joint 'joint6'"):
        messages.parse_joint_state(messages.joint_state(OMY_JOINTS[:5], np.zeros(5)), OMY_JOINTS[:6])
    with pytest.raises(messages.MessageError, match="non-finite"):
        messages.parse_joint_state(messages.joint_state(["a"], [float("nan")]), ["a"])


def test_trajectory_round_trip_keeps_names_positions_and_time():
    q = np.array([0.1, -0.2, 2.5, -0.8, 1.57, 0.0])
    msg = json.loads(json.dumps(messages.joint_trajectory(OMY_JOINTS[:6], q, 0.1)))
    assert msg["points"][0]["time_from_start"] == {"sec": 0, "nanosec": 100_000_000}
    names, positions, duration = messages.parse_joint_trajectory(msg)
    assert names == list(OMY_JOINTS[:6]) and duration == pytest.approx(0.1)
    np.testing.assert_array_equal(positions, q)
    msg["points"][0]["positions"][2] = float("inf")
    with pytest.raises(messages.MessageError, match="non-finite"):
        messages.parse_joint_trajectory(msg)


def test_jpeg_image_round_trip_through_json():
    rng = np.random.default_rng(0)
    img = np.kron(rng.integers(0, 255, (3, 4, 3)), np.ones((32, 32, 1))).astype(np.uint8)  # (96, 128, 3)
    out = messages.parse_compressed_image(json.loads(json.dumps(messages.compressed_image(img, 95))))
    assert out.shape == img.shape and out.dtype == np.uint8
    error = np.abs(out.astype(int) - img).mean()
    assert error < 4 < np.abs(out[..., ::-1].astype(int) - img).mean()  # JPEG: close, and RGB stays RGB
    with pytest.raises(messages.MessageError, match="does not decode"):
        messages.parse_compressed_image({"format": "jpeg", "data": "aGVsbG8="})


def test_pose_array_keeps_planar_poses_with_x_first_quaternions():
    poses = np.array([[0.3, -0.1, 0.5], [0.25, 0.2, -2.0]])
    msg = messages.pose_array(poses)
    q = msg["poses"][1]["orientation"]
    assert q["w"] == pytest.approx(np.cos(-1.0)) and q["z"] == pytest.approx(np.sin(-1.0))
    np.testing.assert_allclose(messages.parse_pose_array(json.loads(json.dumps(msg))), poses, atol=1e-12)
