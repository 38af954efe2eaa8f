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

# Generous watchdog bounds where staleness is not what a test is about: on a loaded 2-core machine
# the simulated OM-Y's thread publishes late now and then.
CALM = SafetyConfig(max_image_age_s=5.0, max_joint_age_s=5.0, max_object_age_s=5.0, max_hold_s=30.0)


def ticks_until(layer, policy, done, limit_s: float = 15.0) -> list:
    """Ticks at 10 Hz until ``done(results)`` (or ``limit_s``)."""
    out, t0 = [], time.monotonic()
    while time.monotonic() - t0 < limit_s:
        out.append(layer.tick(policy))
        if done(out):
            return out
        time.sleep(0.1)
    raise AssertionError(f"not done within {limit_s} s: {[r.events for r in out[-5:]]}")


def test_a_dropped_connection_holds_then_reconnects_and_sends_nothing_stale(sim, backend):
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(max_joint_age_s=0.5, max_hold_s=30.0))
    ticks_until(layer, nudge(), lambda rs: sum(r.sent for r in rs) >= 3)
    assert sim.call(sim.server.drop_clients) == 1
    t_drop = time.monotonic()
    during = ticks_until(layer, nudge(), lambda rs: backend.disconnects and backend.connected)
    t_back = time.monotonic()
    after = ticks_until(layer, nudge(), lambda rs: sum(r.sent for r in rs) >= 3)  # re-subscribed 1 s on
    stale = [i for i, r in enumerate(during + after) if "stale_joints" in r.events]
    assert stale, "the watchdog never saw the joint states go stale"
    assert not any(r.sent for r in (during + after)[stale[0] : stale[-1] + 1])  # held while stale
    assert t_back - t_drop < 5.0 and backend.disconnects == 1 and sim.server.connections_opened == 2
    time.sleep(0.1)
    # Nothing queued while the link was down reached the robot late: no trajectory arrived between
    # the drop and the reconnection, and at most the one command in flight at the drop was lost.
    received = sim.server.received_on(OMY.trajectory_topic)
    assert not any(t_drop < r.t_s < t_back for r in received)
    # (sent counts what the client handed to the socket: those sent before it saw the drop are lost)
    assert len(received) <= backend.sent and any(r.t_s > t_back for r in received)
    assert backend.dropped >= 1  # the hold at the start of the spell could not be sent


def test_a_connection_lost_for_good_ends_with_a_clear_error(sim, backend):
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(max_joint_age_s=0.5, max_hold_s=1.5))
    ticks_until(layer, nudge(), lambda rs: sum(r.sent for r in rs) >= 2)
    sent = len(trajectories(sim))
    sim.server.refuse = True
    sim.call(sim.server.drop_clients)
    t0 = time.monotonic()
    with pytest.raises(RobotError, match=r"no fresh robot data for \d+\.\d s .*joints \d+\.\d s old"):
        ticks_until(layer, nudge(), lambda rs: False)
    assert time.monotonic() - t0 < 1.5 + 0.5 + 3.0  # the hold bound after the staleness bound, some slack
    assert len(trajectories(sim)) == sent  # nothing more reached the robot


def test_stale_images_hold_the_arm(sim, backend):
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(max_image_age_s=0.5, max_joint_age_s=5.0))
    ticks_until(layer, nudge(), lambda rs: sum(r.sent for r in rs) >= 3)
    sim.call(lambda: setattr(sim.sim, "publish_cameras", False))
    time.sleep(0.7)  # the last images are older than the bound now
    held = run_ticks(layer, nudge(), 5)
    assert all({"stale_table", "stale_wrist"} <= set(r.events) and not r.sent for r in held)
    assert layer.report()["held"] >= 1
    received = trajectories(sim)
    np.testing.assert_array_equal(received[-1], received[-2])  # the hold: the last command again
    n_held = len(received)
    sim.call(lambda: setattr(sim.sim, "publish_cameras", True))
    ticks_until(layer, nudge(), lambda rs: sum(r.sent for r in rs) >= 3)
    assert len(trajectories(sim)) > n_held


def test_nan_and_far_poses_are_refused_or_clamped_and_never_reach_the_arm(sim, backend):
    guard = GuardConfig()
    layer = SafetyLayer(backend, guard, CALM)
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
    time.sleep(0.1)
    report = layer.report()
    assert report["guard/rejected_nonfinite"] == 4
    assert report["guard/clipped_workspace"] >= 3 and report["guard/clipped_z"] >= 2
    fk = kinematics(sim)
    poses = np.array([fk.fk(q) for q in trajectories(sim)])
    assert len(poses) == backend.sent == 8 and np.isfinite(poses).all()
    (x0, x1), (y0, y1), (z0, _) = guard.workspace_x_m, guard.workspace_y_m, guard.z_m
    tol = 2e-3  # IK tolerance
    assert (poses[:, 0] >= x0 - tol).all() and (poses[:, 0] <= x1 + tol).all()
    assert (poses[:, 1] >= y0 - tol).all() and (poses[:, 1] <= y1 + tol).all()
    assert (poses[:, 2] >= z0 - tol).all()
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    assert (steps <= guard.max_step_m + tol).all()
