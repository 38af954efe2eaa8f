"""The simulated OM-Y behind rosbridge: the real client's topics, a MuJoCo arm as the robot.

:class:`SimOmy` serves the rig's topics (``conf/robot/omy.yaml`` names) through a
:class:`~upp.robot.rosbridge_server.RosbridgeServer`: it publishes ``/joint_states`` at ``joint_hz``,
both cameras as JPEG ``CompressedImage`` at ``camera_hz`` and the objects' poses as a ``PoseArray``,
and executes each 1-point ``JointTrajectory`` it receives as a JointTrajectoryController would
(linear interpolation from the current target to the point over its ``time_from_start``; a message
naming an unknown joint is refused and counted). Physics runs in real time (it waits for the wall
clock; if the machine cannot keep up, simulated time falls behind and ``lag_s`` says by how much).

:class:`SimServerThread` runs it in a background thread with its own event loop (``robot=sim`` of
``upp-deploy``, tests); ``python -m upp.robot.sim_server`` runs it on its own.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np

from upp.robot import messages
from upp.robot.omy import OmyConfig
from upp.robot.rosbridge_server import RosbridgeServer
from upp.validate import check_positive

log = logging.getLogger(__name__)

T = TypeVar("T")


class SimRobot(Protocol):
    """What the server needs from the simulated arm (:class:`upp.robot.sim_arm.SimArm`)."""

    physics_dt_s: float

    def joint_positions(self) -> np.ndarray:
        """Measured joints (7,): six arm joints and the gripper, rad."""
        ...

    def command_joints(self, joints: np.ndarray) -> None:
        """Position targets (7,) of the joint actuators."""
        ...

    def step(self) -> None:
        """Advance the physics by ``physics_dt_s``."""
        ...

    def render(self, camera: str) -> np.ndarray:
        """RGB image of camera ``table`` or ``wrist``."""
        ...

    def object_poses(self) -> np.ndarray:
        """(N, 3) ``[x_m, y_m, theta_rad]`` of the objects."""
        ...


@dataclass(frozen=True)
class SimServerConfig:
    """The server's side (``conf/robot/sim.yaml``, key ``server``); the scene keys go to the arm."""

    host: str = "127.0.0.1"
    port: int = 9090
    joint_hz: float = 50.0
    camera_hz: float = 15.0
    jpeg_quality: int = 90
    max_catch_up_s: float = 0.1
    """Most simulated time one loop turn may run to catch up the wall clock (the rest is lag)."""

    def __post_init__(self) -> None:
        check_positive(self, "joint_hz", "camera_hz", "max_catch_up_s")
        if not (0 <= int(self.port) < 65536):
            raise ValueError(f"server.port must be 0 (any free port) or a TCP port, got {self.port!r}")
        if not (1 <= int(self.jpeg_quality) <= 100):
            raise ValueError(f"server.jpeg_quality must be 1-100, got {self.jpeg_quality!r}")


@dataclass
class _Segment:
    """The trajectory being executed: from ``start`` at ``t0`` to ``goal`` at ``t0 + duration``."""

    start: np.ndarray
    goal: np.ndarray
    t0: float
    duration: float

    def at(self, t: float) -> np.ndarray:
        s = 1.0 if self.duration <= 0 else min(max((t - self.t0) / self.duration, 0.0), 1.0)
        return self.start + s * (self.goal - self.start)


@dataclass
class SimCounters:
    trajectories: int = 0
    refused: int = 0
    joint_states: int = 0
    images: int = 0
    lag_s: float = 0.0
    received_goals: list[np.ndarray] = field(default_factory=list)


class SimOmy:
    """The robot side of the simulated OM-Y (module docstring).

    Fault switches for tests: ``publish_cameras`` / ``publish_joints`` False stops those topics
    (the robot keeps running), the server's ``refuse`` and ``drop_clients``.
    """

    def __init__(
        self, robot: SimRobot, server: RosbridgeServer, omy: OmyConfig, config: SimServerConfig
    ) -> None:
        self.robot, self.server, self.omy, self.config = robot, server, omy, config
        self.counters = SimCounters()
        self.publish_cameras = True
        self.publish_joints = True
        self._index = {n: i for i, n in enumerate(omy.joint_names)}
        self._target = robot.joint_positions().copy()
        self._segment: _Segment | None = None
        self._sim_t = 0.0
        self._running = False
        server.on_publish(omy.trajectory_topic, self._on_trajectory)

    @property
    def sim_time_s(self) -> float:
        return self._sim_t

    def _on_trajectory(self, msg: dict[str, Any]) -> None:
        try:
            names, positions, duration = messages.parse_joint_trajectory(msg)
            unknown = [n for n in names if n not in self._index]
            if unknown:
                raise messages.MessageError(f"unknown joints {unknown}; this arm has {list(self._index)}")
        except messages.MessageError as err:
            self.counters.refused += 1
            log.error("sim OM-Y: trajectory refused: %s", err)
            return
        start = self._segment.at(self._sim_t) if self._segment is not None else self._target.copy()
        goal = start.copy()
        for n, v in zip(names, positions, strict=True):
            goal[self._index[n]] = v
        self._segment = _Segment(start, goal, self._sim_t, duration)
        self.counters.trajectories += 1
        self.counters.received_goals.append(goal.copy())

    def _advance(self, until_s: float) -> None:
        dt = self.robot.physics_dt_s
        while self._sim_t + dt <= until_s:
            if self._segment is not None:
                self._target = self._segment.at(self._sim_t + dt)
                self.robot.command_joints(self._target)
            self.robot.step()
            self._sim_t += dt

    async def run(self) -> None:
        """Step, publish and serve until :meth:`shutdown`."""
        cfg, omy = self.config, self.omy
        self._running = True
        loop = asyncio.get_running_loop()
        wall0 = loop.time()
        next_joint = next_camera = 0.0
        camera_topics = {c: omy.topic(c) for c in ("table", "wrist")}
        while self._running:
            wall = loop.time() - wall0
            behind = wall - self._sim_t
            if behind > cfg.max_catch_up_s:  # the machine is slower than real time: let time slip
                self.counters.lag_s += behind - cfg.max_catch_up_s
                wall0 += behind - cfg.max_catch_up_s
                wall = loop.time() - wall0
            self._advance(wall)
            if self._sim_t >= next_joint:
                next_joint = self._sim_t + 1.0 / cfg.joint_hz
                if self.publish_joints:
                    q = self.robot.joint_positions()
                    await self.server.publish(
                        omy.joint_states_topic, messages.joint_state(omy.joint_names, q)
                    )
                    if omy.object_poses_topic:
                        poses = messages.pose_array(self.robot.object_poses())
                        await self.server.publish(omy.object_poses_topic, poses)
                    self.counters.joint_states += 1
            if self._sim_t >= next_camera:
                next_camera = self._sim_t + 1.0 / cfg.camera_hz
                if self.publish_cameras and any(self.server.subscribers(t) for t in camera_topics.values()):
                    for camera, topic in camera_topics.items():
                        if self.server.subscribers(topic):
                            image = messages.compressed_image(self.robot.render(camera), cfg.jpeg_quality)
                            await self.server.publish(topic, image)
                    self.counters.images += 1
            # sleep to the next publication; the physics catches up with the wall clock on waking
            pause = min(next_joint, next_camera) - (loop.time() - wall0)
            await asyncio.sleep(max(pause, 0.0))

    def shutdown(self) -> None:
        self._running = False


class SimServerThread:
    """A :class:`SimOmy` and its server in a background thread (``with`` closes it).

    Args:
        make_robot: builds the simulated arm (called in the server's thread: MuJoCo's renderer
            belongs to the thread that made it).
        omy: topic and joint names (the client's config).
        config: the server's rates and address.
    """

    def __init__(self, make_robot: Callable[[], SimRobot], omy: OmyConfig, config: SimServerConfig) -> None:
        self.loop = asyncio.new_event_loop()
        self._ready: Future[None] = Future()
        self._done = threading.Event()
        self.sim: SimOmy | None = None
        self.server = RosbridgeServer(config.host, config.port)
        self._thread = threading.Thread(
            target=self._main, args=(make_robot, omy, config), name="sim-omy", daemon=True
        )
        self._thread.start()
        self._ready.result(timeout=120)

    def _main(self, make_robot: Callable[[], SimRobot], omy: OmyConfig, config: SimServerConfig) -> None:
        asyncio.set_event_loop(self.loop)
        try:
            robot = make_robot()
            self.sim = SimOmy(robot, self.server, omy, config)
            self.loop.run_until_complete(self.server.start())
        except BaseException as err:
            self._ready.set_exception(err)
            self._done.set()
            return
        self._ready.set_result(None)
        try:
            self.loop.run_until_complete(self.sim.run())
            self.loop.run_until_complete(self.server.close())
        finally:
            close = getattr(robot, "close", None)
            if close is not None:
                close()
            self._done.set()

    @property
    def url(self) -> str:
        return self.server.url

    def call(self, fn: Callable[[], T], timeout_s: float = 10.0) -> T:
        """Run ``fn`` in the server's thread (between loop turns) and return its result."""
        future: Future[T] = Future()

        def run() -> None:
            try:
                future.set_result(fn())
            except BaseException as err:
                future.set_exception(err)

        self.loop.call_soon_threadsafe(run)
        return future.result(timeout=timeout_s)

    def close(self) -> None:
        if self.sim is not None and not self._done.is_set():
            self.loop.call_soon_threadsafe(self.sim.shutdown)
        self._done.wait(timeout=10)
        self._thread.join(timeout=10)

    def __enter__(self) -> SimServerThread:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def main(argv: list[str] | None = None) -> None:
    """``python -m upp.robot.sim_server --scene table1/displacement --seed 0 --port 9090``."""
    from upp.robot.sim_arm import SimArm, SimArmConfig

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=9090)
    p.add_argument("--scene", default="table1/displacement")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--joint-hz", type=float, default=50.0)
    p.add_argument("--camera-hz", type=float, default=15.0)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    omy = OmyConfig(object_poses_topic="/upp/object_poses")
    config = SimServerConfig(args.host, args.port, args.joint_hz, args.camera_hz)
    arm_cfg = SimArmConfig(scene=args.scene, seed=args.seed)
    with SimServerThread(lambda: SimArm(arm_cfg), omy, config) as server:
        print(
            f"simulated OM-Y on {server.url} (scene {args.scene} seed {args.seed}); Ctrl-C stops it",
            flush=True,
        )
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass


if __name__ == "__main__":
    main()
