"""Faults between a policy and the OM-Y, each through the real stack: the simulated OM-Y's websocket
server, the real roslibpy client, the safety layer; what reached the robot is read on the server."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.robot.conftest import OMY, kinematics, nudge, run_ticks, trajectories
from upp.robot.protocol import RobotError
from upp.robot.safety import SafetyConfig, SafetyLayer
from upp.runtime.guard import GuardConfig


def test_a_dropped_connection_holds_then_reconnects_and_sends_nothing_stale(sim, backend):
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(max_hold_s=8.0))
    run_ticks(layer, nudge(), 3)
    time.sleep(0.05)
    assert backend.sent == 3 == len(trajectories(sim))
    assert sim.call(sim.server.drop_clients) == 1
    t_drop = time.monotonic()
    during = run_ticks(layer, nudge(), 100, until=lambda: backend.disconnects and backend.connected)
    t_back = time.monotonic()
    sent_before = backend.sent
    after = run_ticks(
        layer, nudge(), 60, until=lambda: backend.sent >= sent_before + 3
    )  # roslibpy re-subscribes 1 s on
    first_stale = next(i for i, r in enumerate(during) if "stale_joints" in r.events)
    assert first_stale <= 3 and not any(r.sent for r in during[first_stale:])  # held until the link is back
    assert t_back - t_drop < 5.0 and backend.disconnects == 1 and sim.server.connections_opened == 2
    assert sum(r.sent for r in after) >= 3  # fresh data again: commands flow
    assert all("held" not in r.events for r in after)  # one hold per stale spell, at its start
    time.sleep(0.05)
    # Nothing queued while the link was down reached the robot late: every trajectory after the drop
    # arrived after the reconnection; at most the one command in flight at the drop was lost.
    received = sim.server.received_on(OMY.trajectory_topic)
    assert not any(t_drop < r.t_s < t_back for r in received)
    assert backend.sent - 1 <= len(received) <= backend.sent
    assert backend.dropped >= 1  # the hold at the start of the spell could not be sent


def test_a_connection_lost_for_good_ends_with_a_clear_error(sim, backend):
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(max_hold_s=1.0))
    run_ticks(layer, nudge(), 2)
    sim.server.refuse = True
    sim.call(sim.server.drop_clients)
    t0 = time.monotonic()
    with pytest.raises(RobotError, match=r"no fresh robot data for 1\.\d s .*joints .* s old"):
        run_ticks(layer, nudge(), 100)
    assert 1.0 < time.monotonic() - t0 < 4.0
    assert len(trajectories(sim)) == 2 and backend.sent - 2 <= 1  # at most one lost in the dying socket


def test_stale_images_hold_the_arm(sim, backend):
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(max_image_age_s=0.3))
    run_ticks(layer, nudge(), 3)
    sim.call(lambda: setattr(sim.sim, "publish_cameras", False))
    held = run_ticks(layer, nudge(), 12)
    n_held = len(trajectories(sim))
    stale = [r for r in held if "stale_table" in r.events]
    assert stale and all(not r.sent for r in stale) and any("stale_wrist" in r.events for r in stale)
    assert layer.report()["held"] == 1  # one hold for the spell: the last command re-sent
    sent = trajectories(sim)
    np.testing.assert_array_equal(sent[-1], sent[-2])
    sim.call(lambda: setattr(sim.sim, "publish_cameras", True))
    resumed = run_ticks(layer, nudge(), 5)
    assert sum(r.sent for r in resumed) >= 3 and len(trajectories(sim)) > n_held


def test_nan_and_far_poses_are_refused_or_clamped_and_never_reach_the_arm(sim, backend):
    guard = GuardConfig()
    layer = SafetyLayer(backend, guard, SafetyConfig())
    far = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    bad = [
        lambda obs: np.full(7, np.nan),
        lambda obs: obs.ee_pose + far,  # 1 m beyond the box in x
        lambda obs: (
            obs.ee_pose - np.array([0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
        ),  # 1 m off in y, below the table
        lambda obs: np.array([0.3, 0.0, 0.008, np.inf, 0.0, 0.0, 0.0]),
    ]
    for policy in bad * 2:
        run_ticks(layer, policy, 1)
    report = layer.report()
    assert report["guard/rejected_nonfinite"] == 4
    assert report["guard/clipped_workspace"] >= 3 and report["guard/clipped_z"] >= 2
    fk = kinematics(sim)
    poses = np.array([fk.fk(q) for q in trajectories(sim)])
    assert len(poses) == backend.sent and np.isfinite(poses).all()
    (x0, x1), (y0, y1), (z0, _) = guard.workspace_x_m, guard.workspace_y_m, guard.z_m
    tol = 2e-3  # IK tolerance and the arm's tracking between ticks
    assert (poses[:, 0] >= x0 - tol).all() and (poses[:, 0] <= x1 + tol).all()
    assert (poses[:, 1] >= y0 - tol).all() and (poses[:, 1] <= y1 + tol).all()
    assert (poses[:, 2] >= z0 - tol).all()
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    assert (steps <= guard.max_step_m + tol).all()
