"""Shared fixtures of the simulator tests: one env per module (GL contexts are costly to create)."""

from __future__ import annotations

import math

import pytest

from upp.sim import EnvConfig, ObjectSpec, PushEnv, SceneSpec, TaskSpec


@pytest.fixture(scope="module")
def env():
    e = PushEnv(EnvConfig())
    yield e
    e.close()


def push_scene(theta_rad: float = math.pi / 2, x_m: float = 0.30, y_m: float = 0.0, **obj) -> SceneSpec:
    """One block ahead of the gripper (which starts at x = 0.20), to be pushed along +x; the
    displacement goal lies far off the push line so that no push test ends in success."""
    return SceneSpec(
        (ObjectSpec(x_m, y_m, theta_rad, **obj),),
        TaskSpec("displacement", 0, goal_xy_m=(0.42, -0.22)),
        ee_start_xy_m=(0.20, y_m),
    )
