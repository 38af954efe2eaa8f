"""The safety layer's checks on a small in-memory robot (the fault tests drive the real stack)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp.robot.protocol import Observation, RobotError
from upp.robot.safety import SafetyConfig, SafetyLayer
from upp.runtime.guard import GuardConfig

HOME = np.array([0.30, 0.0, 0.008, 1.0, 0.0, 0.0, 0.0])


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class ListBackend:
    """Joints = (x, y, z, yaw, 0, 0, gripper) of the pose: a kinematics the test can read back."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.pose = HOME.copy()
        self.stamps = dict.fromkeys(("table", "wrist", "joints"), clock.t)
        self.sent: list[np.ndarray] = []
        self.holds = 0
        self.stopped = False
        self.fail_ik = False

    @staticmethod
    def joints_of(pose: np.ndarray) -> np.ndarray:
        yaw = 2.0 * math.atan2(pose[6], pose[3])
        return np.array([pose[0], pose[1], pose[2], yaw, 0.0, 0.0, 0.5])

    def observe(self) -> Observation:
        img = np.zeros((4, 4, 3), np.uint8)
        return Observation(img, img, self.pose.copy(), self.joints_of(self.pose), dict(self.stamps))

    def solve(self, pose: np.ndarray, joints: np.ndarray) -> np.ndarray | None:
        return None if self.fail_ik else self.joints_of(pose)

    def command_joints(self, joints: np.ndarray) -> None:
        self.sent.append(np.asarray(joints).copy())

    def command(self, pose: np.ndarray) -> bool:
        self.command_joints(self.joints_of(pose))
        return True

    def hold(self) -> None:
        self.holds += 1

    def stop(self) -> None:
        self.stopped = True

    def close(self) -> None:
        pass


@pytest.fixture
def rig() -> tuple[ListBackend, Clock]:
    clock = Clock()
    return ListBackend(clock), clock


def test_a_normal_pose_is_sent_unchanged(rig):
    backend, clock = rig
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(), clock=clock)
    target = HOME + np.array([0.01, -0.01, 0, 0, 0, 0, 0])
    result = layer.tick(lambda obs: target)
    assert result.sent and result.events == []
    np.testing.assert_allclose(backend.sent[-1], backend.joints_of(target))
    assert layer.interventions() == 0


@pytest.mark.parametrize("bad", [np.full(7, np.nan), np.array([0.3, 0.0, np.inf, 1, 0, 0, 0])])
def test_a_non_finite_pose_is_rejected_and_the_arm_stays(rig, bad):
    backend, clock = rig
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(), clock=clock)
    result = layer.tick(lambda obs: bad)
    assert result.events == ["guard/rejected_nonfinite"]
    assert layer.report()["guard/rejected_nonfinite"] == 1
    assert all(np.isfinite(q).all() for q in backend.sent)
    np.testing.assert_allclose(backend.sent[-1][:3], HOME[:3])  # the held pose: where it is


def test_a_pose_a_metre_outside_the_box_is_clamped_to_the_box_and_the_step(rig):
    backend, clock = rig
    guard = GuardConfig()
    layer = SafetyLayer(backend, guard, SafetyConfig(), clock=clock)
    result = layer.tick(lambda obs: HOME + np.array([1.0, 0.0, -0.5, 0, 0, 0, 0]))
    assert {"guard/clipped_workspace", "guard/clipped_z", "guard/clipped_step"} <= set(result.events)
    sent = backend.sent[-1]
    assert guard.workspace_x_m[0] <= sent[0] <= guard.workspace_x_m[1]
    assert sent[2] == pytest.approx(guard.z_m[0])
    assert np.hypot(sent[0] - HOME[0], sent[1] - HOME[1]) == pytest.approx(guard.max_step_m)


def test_stale_images_hold_without_asking_the_policy_then_give_up(rig):
    backend, clock = rig
    cfg = SafetyConfig(max_image_age_s=0.5, max_hold_s=2.0)
    layer = SafetyLayer(backend, GuardConfig(), cfg, clock=clock)
    asked: list[int] = []
    clock.t += 0.6  # the table image is 0.6 s old; the others refresh
    backend.stamps.update(wrist=clock.t, joints=clock.t)
    result = layer.tick(lambda obs: asked.append(1) or HOME)
    assert not result.sent and asked == [] and backend.holds == 1
    assert result.events == ["stale_table", "held"]
    clock.t += 1.0
    backend.stamps.update(wrist=clock.t, joints=clock.t)
    layer.tick(lambda obs: HOME)
    assert backend.holds == 1  # one hold per stale spell
    clock.t += 1.5
    with pytest.raises(RobotError, match=r"no fresh robot data .*table 3\.1 s old"):
        layer.tick(lambda obs: HOME)
    assert backend.sent == []
    assert layer.report()["stale_table"] == 3


def test_a_joint_step_beyond_the_limit_is_refused(rig):
    backend, clock = rig
    layer = SafetyLayer(
        backend, GuardConfig(max_step_m=0.05), SafetyConfig(max_joint_step_rad=0.02), clock=clock
    )
    result = layer.tick(lambda obs: HOME + np.array([0.04, 0, 0, 0, 0, 0, 0]))  # "joint 1" moves 0.04
    assert result.events == ["rejected_joint_step", "held"] and backend.sent == []
    assert backend.holds == 1


def test_an_ik_failure_holds(rig):
    backend, clock = rig
    backend.fail_ik = True
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(), clock=clock)
    result = layer.tick(lambda obs: HOME)
    assert result.events == ["ik_failed", "held"] and backend.sent == [] and backend.holds == 1


def test_after_a_hold_the_next_step_starts_from_the_arm_not_the_refused_command(rig):
    backend, clock = rig
    layer = SafetyLayer(backend, GuardConfig(max_step_m=0.05), SafetyConfig(), clock=clock)
    backend.fail_ik = True
    layer.tick(lambda obs: HOME + np.array([0.04, 0, 0, 0, 0, 0, 0]))  # refused: the arm stays
    backend.fail_ik = False
    result = layer.tick(lambda obs: HOME + np.array([0.10, 0, 0, 0, 0, 0, 0]))
    assert result.sent and backend.sent[-1][0] == pytest.approx(HOME[0] + 0.05)  # not 0.04 + 0.05


def test_dry_run_logs_and_sends_nothing(rig, caplog):
    backend, clock = rig
    layer = SafetyLayer(backend, GuardConfig(), SafetyConfig(dry_run=True), clock=clock)
    with caplog.at_level("INFO", logger="upp.robot.safety"):
        result = layer.tick(lambda obs: HOME)
        layer.stop("end")
    assert not result.sent and result.joints is not None
    assert backend.sent == [] and backend.holds == 0 and not backend.stopped
    assert layer.report()["dry_run"] == 1
    assert "dry run, not sent" in caplog.text


def test_bad_limits_are_refused():
    with pytest.raises(ValueError, match="max_joint_step_rad must be a positive number"):
        SafetyConfig(max_joint_step_rad=0)
    with pytest.raises(ValueError, match="dry_run must be true or false"):
        SafetyConfig(dry_run="yes")
    with pytest.raises(ValueError, match="not among"):
        SafetyLayer(ListBackend(Clock()), streams=("table", "lidar"))
