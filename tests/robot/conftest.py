"""A simulated OM-Y server (real websocket server, MuJoCo arm) and the real roslibpy client to it."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import torchvision.ops  # noqa: F401  before any EGL render: see below

# Importing torchvision.ops (it loads triton's bundled LLVM) after Mesa's llvmpipe has rendered
# through EGL in the same process crashes it (SIGSEGV). upp-deploy loads the policy before it
# starts a simulated arm; these tests start simulated arms before an in-process deploy loads one.
from upp.robot.omy import OmyBackend, OmyConfig
from upp.robot.safety import SafetyLayer, TickResult

SCENE = "table1/displacement"
SEED = 54  # cpu_x3 pushes this scene's block to its goal in PushEnv (its golden record)
OMY = OmyConfig(object_poses_topic="/upp/object_poses", reconnect_max_delay_s=0.5, connect_timeout_s=20.0)


def make_sim(seed: int = SEED, **server: object):
    from upp.robot.sim_arm import SimArm, SimArmConfig
    from upp.robot.sim_server import SimServerConfig, SimServerThread

    arm = SimArmConfig(scene=SCENE, seed=seed, image_width_px=160, image_height_px=120)
    return SimServerThread(lambda: SimArm(arm), OMY, SimServerConfig(port=0, **server))


@pytest.fixture
def sim() -> Iterator[object]:
    with make_sim() as server:
        yield server


@pytest.fixture
def backend(sim) -> Iterator[OmyBackend]:
    b = OmyBackend(dataclasses.replace(OMY, url=sim.url), kinematics(sim))
    b.wait_for_data(("joints", "table", "wrist", "objects"))
    yield b
    b.close()


def kinematics(sim):
    """The client's kinematics for the simulated arm (its base below the table top)."""
    from upp.robot.kinematics import OmyKinematics

    return OmyKinematics(sim.call(lambda: sim.sim.robot.base_pos_m))


def trajectories(sim) -> list[np.ndarray]:
    """The arm-joint targets of every JointTrajectory the server received, in order."""
    from upp.robot import messages

    return [messages.parse_joint_trajectory(r.msg)[1] for r in sim.server.received_on(OMY.trajectory_topic)]


def run_ticks(
    layer: SafetyLayer, policy: Callable, n: int, hz: float = 10.0, until: Callable[[], bool] | None = None
) -> list[TickResult]:
    """``n`` ticks at ``hz`` (fewer if ``until()`` turns true)."""
    out = []
    for _ in range(n):
        out.append(layer.tick(policy))
        if until is not None and until():
            break
        time.sleep(1.0 / hz)
    return out


def nudge(dx: float = 0.003) -> Callable:
    """A policy that asks for a small step in +x from the measured pose each tick."""
    return lambda obs: obs.ee_pose + np.array([dx, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
