"""The OM-Y through rosbridge: ROS 2 topics from a policy machine without ROS (``roslibpy``).

:class:`OmyBackend` subscribes ``/joint_states`` and the two cameras' ``CompressedImage`` topics
(and, where a perception source publishes them, object poses as a ``PoseArray``), and drives the
arm with 1-point ``JointTrajectory`` messages on ``/arm_controller/joint_trajectory``; the EE pose
is forward kinematics of the measured joints and commanded poses are solved client-side (IK seeded
with the measured joints), as on the authors' rig. Topic names, joint names and the URL come from
``conf/robot/`` (:class:`OmyConfig`).

Connection loss: roslibpy reconnects by itself (and re-subscribes); meanwhile no message arrives,
so the safety layer's watchdog holds and, after ``safety.max_hold_s``, ends the session. roslibpy
*queues* a message published while disconnected and sends it after reconnecting; a stale command
must never reach the arm late, so this backend sends nothing while disconnected (counted in
:attr:`OmyBackend.dropped`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from upp.robot import messages
from upp.robot.protocol import Observation, RobotError
from upp.validate import check_positive

log = logging.getLogger(__name__)

OMY_JOINTS: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6", "rh_r1_joint")
"""The rig's joint order: six arm joints, then the gripper."""


class ArmKinematics(Protocol):
    """Forward and inverse kinematics of the arm in the dataset's pose convention."""

    def fk(self, joints: np.ndarray) -> np.ndarray:
        """EE pose (7,) of arm joints (6,)."""
        ...

    def ik(self, pose: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        """Arm joints (6,) reaching ``pose`` from ``seed`` (6,); None where it fails."""
        ...


@dataclass(frozen=True)
class OmyConfig:
    """The rig's ROS side (``conf/robot/omy.yaml``).

    Args:
        url: the rosbridge websocket, ``ws://host:9090``.
        joint_names: joint1..joint6 and the gripper, in that order (reordered by name on receipt).
        joint_states_topic, trajectory_topic: state in, commands out.
        camera_topic: template with ``{name}``; ``table_camera``, ``wrist_camera`` fill it.
        object_poses_topic: a ``PoseArray`` of the objects (None: the rig has no tracker).
        point_time_s: ``time_from_start`` of each command's point (one control tick).
        command_gripper: include the gripper in commands (False: the arm joints alone, the
            controller's ``allow_partial_joints_goal``; the gripper keeps its opening).
        connect_timeout_s: how long to wait for rosbridge and for the first messages.
        reconnect_max_delay_s: longest wait between reconnection attempts.
    """

    url: str = "ws://localhost:9090"
    joint_names: tuple[str, ...] = OMY_JOINTS
    joint_states_topic: str = "/joint_states"
    trajectory_topic: str = "/arm_controller/joint_trajectory"
    camera_topic: str = "/camera/{name}/color/image_raw/compressed"
    table_camera: str = "camera_scene1"
    wrist_camera: str = "camera_wrist"
    object_poses_topic: str | None = None
    point_time_s: float = 0.1
    command_gripper: bool = False
    connect_timeout_s: float = 10.0
    reconnect_max_delay_s: float = 2.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(str(n) for n in self.joint_names))
        if len(self.joint_names) != 7 or len(set(self.joint_names)) != 7:
            raise ValueError(
                f"robot.joint_names must be 7 distinct names (6 arm joints, gripper), got {self.joint_names}"
            )
        if not str(self.url).startswith(("ws://", "wss://")):
            raise ValueError(f"robot.url must be a websocket URL ws://host:port, got {self.url!r}")
        if "{name}" not in self.camera_topic:
            raise ValueError(f"robot.camera_topic must contain '{{name}}', got {self.camera_topic!r}")
        check_positive(self, "point_time_s", "connect_timeout_s", "reconnect_max_delay_s")

    def topic(self, camera: str) -> str:
        """The CompressedImage topic of camera ``table`` or ``wrist``."""
        name = {"table": self.table_camera, "wrist": self.wrist_camera}[camera]
        return self.camera_topic.format(name=name)


@dataclass
class _Latest:
    """The newest raw message of each stream with its arrival time (written by roslibpy's thread)."""

    msgs: dict[str, Any] = field(default_factory=dict)
    stamps: dict[str, float] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def put(self, stream: str, msg: Any) -> None:
        with self.lock:
            self.msgs[stream] = msg
            self.stamps[stream] = time.monotonic()
            self.counts[stream] = self.counts.get(stream, 0) + 1

    def get(self) -> tuple[dict[str, Any], dict[str, float]]:
        with self.lock:
            return dict(self.msgs), dict(self.stamps)


class OmyBackend:
    """:class:`~upp.robot.protocol.RobotBackend` of the OM-Y over rosbridge (module docstring)."""

    def __init__(self, config: OmyConfig, kinematics: ArmKinematics) -> None:
        import roslibpy

        self.config = config
        self.kinematics = kinematics
        self.dropped = 0  # commands not sent because the connection was down
        self.sent = 0
        self.disconnects = 0
        self._latest = _Latest()
        self._last_command: np.ndarray | None = None
        self._stopped = False
        self._connected = threading.Event()
        factory = roslibpy.comm.select_factory()
        if hasattr(factory, "set_max_delay"):
            factory.set_max_delay(config.reconnect_max_delay_s)
            factory.set_initial_delay(min(0.5, config.reconnect_max_delay_s))
        self.ros = roslibpy.Ros(host=config.url)
        self.ros.on("close", self._on_close)
        self.ros.on("ready", self._on_ready)
        try:
            self.ros.run(timeout=config.connect_timeout_s)
        except Exception as err:
            self._shutdown_connection()
            raise RobotError(
                f"could not connect to rosbridge at {config.url} within {config.connect_timeout_s} s ({err}); "
                "is rosbridge_server running there (ros2 launch rosbridge_server rosbridge_websocket_launch.xml)?"
            ) from None
        self._connected.set()
        self._topics: list[Any] = []
        self._subscribe(config.joint_states_topic, messages.JOINT_STATE, "joints")
        self._subscribe(config.topic("table"), messages.COMPRESSED_IMAGE, "table")
        self._subscribe(config.topic("wrist"), messages.COMPRESSED_IMAGE, "wrist")
        if config.object_poses_topic:
            self._subscribe(config.object_poses_topic, messages.POSE_ARRAY, "objects")
        self._trajectory = roslibpy.Topic(self.ros, config.trajectory_topic, messages.JOINT_TRAJECTORY)
        self._trajectory.advertise()

    # ------------------------------------------------------------------------------ connection
    def _subscribe(self, name: str, msg_type: str, stream: str) -> None:
        import roslibpy

        topic = roslibpy.Topic(self.ros, name, msg_type, queue_length=1)
        topic.subscribe(lambda msg, s=stream: self._latest.put(s, msg))
        self._topics.append(topic)

    def _on_close(self, *_: Any) -> None:
        if self._connected.is_set():
            self.disconnects += 1
            log.warning(
                "rosbridge connection to %s lost; reconnecting (the arm holds its last command)",
                self.config.url,
            )
        self._connected.clear()

    def _on_ready(self, *_: Any) -> None:
        if self.disconnects and not self._connected.is_set():
            log.warning("rosbridge connection to %s is back", self.config.url)
        self._connected.set()

    @property
    def connected(self) -> bool:
        return self._connected.is_set() and bool(self.ros.is_connected)

    def wait_for_data(self, streams: tuple[str, ...] = ("joints", "table", "wrist")) -> None:
        """Block until every stream in ``streams`` has delivered a message (``connect_timeout_s``)."""
        deadline = time.monotonic() + self.config.connect_timeout_s
        while time.monotonic() < deadline:
            _, stamps = self._latest.get()
            if all(s in stamps for s in streams):
                return
            time.sleep(0.02)
        _, stamps = self._latest.get()
        missing = {s: self._stream_topic(s) for s in streams if s not in stamps}
        raise RobotError(
            f"no message within {self.config.connect_timeout_s} s on {missing} from {self.config.url}; "
            "check the topic names in conf/robot/ (ros2 topic list on the robot)"
        )

    def _stream_topic(self, stream: str) -> str | None:
        c = self.config
        return {"joints": c.joint_states_topic, "objects": c.object_poses_topic}.get(stream) or c.topic(
            stream
        )

    # ------------------------------------------------------------------------------ protocol
    def observe(self) -> Observation:
        msgs, stamps = self._latest.get()
        missing = [s for s in ("joints", "table", "wrist") if s not in msgs]
        if missing:
            raise RobotError(f"no {missing} received yet from {self.config.url}; call wait_for_data() first")
        joints = messages.parse_joint_state(msgs["joints"], self.config.joint_names)
        objects = messages.parse_pose_array(msgs["objects"]) if "objects" in msgs else None
        return Observation(
            table=messages.parse_compressed_image(msgs["table"]),
            wrist=messages.parse_compressed_image(msgs["wrist"]),
            ee_pose=self.kinematics.fk(joints[:6]),
            joints=joints,
            stamps=stamps,
            object_poses=objects,
        )

    def solve(self, pose: np.ndarray, joints: np.ndarray) -> np.ndarray | None:
        arm = self.kinematics.ik(np.asarray(pose, dtype=np.float64), np.asarray(joints[:6], dtype=np.float64))
        if arm is None:
            return None
        return np.concatenate(
            [np.asarray(arm, dtype=np.float64).reshape(6), np.asarray(joints[6:7], dtype=np.float64)]
        )

    def command_joints(self, joints: np.ndarray) -> None:
        joints = np.asarray(joints, dtype=np.float64).reshape(-1)
        if joints.shape != (7,) or not np.isfinite(joints).all():
            raise ValueError(f"joint targets must be 7 finite numbers, got {joints!r}")
        if self._stopped:
            raise RobotError("the backend was stopped; open a new one to command the arm again")
        self._send(joints)

    def _send(self, joints: np.ndarray) -> threading.Event:
        """Hand a command to roslibpy's event loop, which publishes it only if the link is up there
        (the connection state and roslibpy's queue live in that thread: checked anywhere else, a
        command could slip into the queue of a dropping connection and reach the arm late)."""
        import roslibpy

        n = 7 if self.config.command_gripper else 6
        msg = roslibpy.Message(
            messages.joint_trajectory(self.config.joint_names[:n], joints[:n], self.config.point_time_s)
        )
        self._last_command = joints.copy()
        done = threading.Event()
        self.ros.call_later(0, lambda: self._publish_if_connected(msg, done))
        return done

    def _publish_if_connected(self, msg: Any, done: threading.Event) -> None:
        """In roslibpy's event loop: publish, or count the command as dropped."""
        try:
            if not (self._connected.is_set() and self.ros.is_connected):
                self.dropped += 1
                log.warning(
                    "rosbridge at %s is down: command not sent (%d dropped)", self.config.url, self.dropped
                )
                return
            self._trajectory.publish(msg)
            self.sent += 1
        finally:
            done.set()

    def command(self, pose: np.ndarray) -> bool:
        obs = self.observe()
        joints = self.solve(pose, obs.joints)
        if joints is None:
            return False
        self.command_joints(joints)
        return True

    def hold(self) -> threading.Event | None:
        """Re-send the last command (the arm settles where it was going); before any command, the
        measured joints. Returns the event set once the command went out (or was dropped)."""
        if self._last_command is not None:
            return self._send(self._last_command)
        msgs, _ = self._latest.get()
        if "joints" in msgs:
            return self._send(messages.parse_joint_state(msgs["joints"], self.config.joint_names))
        return None

    def stop(self) -> None:
        """Hold, and wait (1 s at most) until the hold went out: a close right after must not cut it."""
        if not self._stopped:
            done = self.hold()
            self._stopped = True
            if done is not None and not done.wait(timeout=1.0):
                log.warning("the final hold to %s did not go out within 1 s", self.config.url)

    def close(self) -> None:
        for topic in self._topics:
            topic.unsubscribe()
        self._trajectory.unadvertise()
        self._shutdown_connection()

    def _shutdown_connection(self) -> None:
        """Close the websocket and stop roslibpy's reconnection attempts (the event loop stays for
        other connections in this process)."""
        self._connected.clear()
        stop_trying = getattr(self.ros.factory, "stopTrying", None)
        if stop_trying is not None:
            from twisted.internet import reactor

            reactor.callFromThread(stop_trying)
        try:
            self.ros.close(timeout=2)
        except Exception as err:  # closing an already broken connection
            log.info("rosbridge close: %s", err)

    def stats(self) -> Mapping[str, int]:
        """Messages received per stream, commands sent and dropped."""
        with self._latest.lock:
            counts = dict(self._latest.counts)
        return {
            **{f"received/{k}": v for k, v in counts.items()},
            "sent": self.sent,
            "dropped": self.dropped,
            "disconnects": self.disconnects,
        }
