"""The motion guard: analytic cases, and a bounded seeded fuzz of 2,000 commands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp.runtime.guard import EVENTS, GuardConfig, MotionGuard

HOME = np.array([0.30, 0.0, 0.008, 1.0, 0.0, 0.0, 0.0])


def yaw_pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    return np.array([x, y, z, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def test_a_safe_command_passes_unchanged_and_counts_nothing():
    guard = MotionGuard()
    a = yaw_pose(0.31, 0.01, 0.008, 0.1)
    np.testing.assert_array_equal(guard(a, HOME), a)
    assert guard.report() == {"ticks": 1, **{e: 0 for e in EVENTS}}


def test_step_and_yaw_step_are_limited_from_the_previous_command():
    cfg = GuardConfig(max_step_m=0.05, max_yaw_step_rad=0.5)
    guard = MotionGuard(cfg)
    first = guard(yaw_pose(0.45, 0.0, 0.008, 2.0), HOME)  # 15 cm and 2 rad away
    assert np.hypot(first[0] - 0.30, first[1]) == pytest.approx(0.05)
    assert 2 * math.atan2(first[6], first[3]) == pytest.approx(0.5)
    second = guard(yaw_pose(0.45, 0.0, 0.008, 2.0), HOME)  # the reference is the last command
    assert second[0] == pytest.approx(0.40)
    assert guard.report()["clipped_step"] == 2 and guard.report()["clipped_yaw_step"] == 2


def test_after_a_rebase_the_step_is_measured_from_the_measured_pose():
    guard = MotionGuard(GuardConfig(max_step_m=0.05))
    guard(yaw_pose(0.45, 0.0, 0.008, 0.0), HOME)  # commanded 0.35, never executed
    guard.rebase()
    again = guard(yaw_pose(0.45, 0.0, 0.008, 0.0), HOME)
    assert again[0] == pytest.approx(0.35) and guard.report()["clipped_step"] == 2


def test_box_and_floor_clip_and_nan_holds():
    guard = MotionGuard(GuardConfig(max_step_m=10.0))
    out = guard(yaw_pose(5.0, -5.0, -1.0, 0.0), HOME)
    np.testing.assert_allclose(out[:3], [0.45, -0.30, 0.005])
    held = guard(np.full(7, np.nan), HOME)
    np.testing.assert_allclose(held[:3], out[:3])  # holds the last command
    assert guard.report()["rejected_nonfinite"] == 1 and guard.report()["clipped_z"] == 1
    with pytest.raises(ValueError, match="measured EE pose"):
        guard(HOME, np.full(7, np.nan))


@pytest.mark.parametrize(
    "bad",
    [
        {"workspace_x_m": (0.45, 0.15)},
        {"z_m": (0.0, float("nan"))},
        {"max_step_m": 0},
        {"max_step_m": float("inf")},
        {"max_yaw_step_rad": "0.2"},
        {"workspace_y_m": (1.0,)},
    ],
)
def test_bad_limits_are_refused_by_name(bad: dict):
    with pytest.raises(ValueError, match=f"guard.{next(iter(bad))}"):
        GuardConfig(**bad)


def _wild(rng: np.random.Generator, n: int) -> np.ndarray:
    """Values from every corner: NaN, +-inf, huge, tiny, negative, zero, in range."""
    pool = np.array([np.nan, np.inf, -np.inf, 1e308, -1e308, 1e9, -1e9, 1e-300, -0.0, 0.0, 1.0, -1.0])
    out = rng.uniform(-1.0, 1.0, n)
    pick = rng.random(n) < 0.35
    out[pick] = rng.choice(pool, int(pick.sum()))
    return out


def test_fuzz_2000_commands_never_leave_the_box_or_go_non_finite():
    cfg = GuardConfig()
    rng = np.random.default_rng(20261217)
    guard = MotionGuard(cfg)
    measured = HOME.copy()
    crashes = 0
    previous = None
    for i in range(2000):
        if i % 100 == 0:
            guard.reset()
            previous = None
        kind = rng.integers(4)
        if kind == 0:
            action = _wild(rng, 7)
        elif kind == 1:
            action = yaw_pose(*rng.uniform([0.0, -0.5, -0.1], [0.6, 0.5, 0.2]), rng.uniform(-10, 10))
        elif kind == 2:
            action = np.concatenate(
                [rng.uniform(-1e6, 1e6, 3), rng.normal(size=4) * 10.0 ** rng.integers(-8, 8)]
            )
        else:
            action = _wild(rng, int(rng.integers(0, 10)))  # wrong length too
        try:
            out = guard(action, measured)
        except ValueError:
            crashes += 1
            continue
        assert out.shape == (7,) and np.isfinite(out).all()
        assert cfg.workspace_x_m[0] <= out[0] <= cfg.workspace_x_m[1]
        assert cfg.workspace_y_m[0] <= out[1] <= cfg.workspace_y_m[1]
        assert cfg.z_m[0] <= out[2] <= cfg.z_m[1]
        assert np.linalg.norm(out[3:]) == pytest.approx(1.0, abs=1e-3)
        ref = previous if previous is not None else measured
        assert np.hypot(*(out[:2] - ref[:2])) <= cfg.max_step_m + 1e-9
        previous = out
        measured = out  # the arm follows
    assert crashes == 0
    assert guard.report()["ticks"] > 0
