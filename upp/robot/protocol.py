"""The robot protocol: what the safety layer and ``upp-deploy`` need from any robot.

A backend measures (:meth:`RobotBackend.observe`: both camera images, the EE pose and the joints,
each with the time it arrived) and moves (:meth:`RobotBackend.command` an EE pose, or in two steps:
:meth:`RobotBackend.solve` its joint targets, then :meth:`RobotBackend.command_joints`, which lets
the safety layer check the joint step before anything is sent). Poses follow the dataset's
convention (``[x, y, z, qw, qx, qy, qz]``, world = robot base, tool down at identity); joints are
``joint1..joint6`` and the gripper, in radians. Times are ``time.monotonic()`` seconds on the policy
machine, the clock the watchdog compares them with.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

STREAMS: tuple[str, ...] = ("table", "wrist", "joints", "objects")
"""The timestamped parts of an observation (``objects`` only where the backend measures them)."""


class RobotError(RuntimeError):
    """The robot cannot go on (connection lost beyond its bound, no data at start, ...)."""


@dataclass(frozen=True)
class Observation:
    """One measurement of the robot.

    Attributes:
        table, wrist: RGB images (H, W, 3) uint8 of the table and wrist cameras.
        ee_pose: (7,) float64 EE pose from the measured joints (forward kinematics).
        joints: (7,) float64 measured joint positions, rad (``joint1..joint6``, gripper).
        stamps: arrival time of each part in :data:`STREAMS` it has (``time.monotonic()`` s).
        object_poses: (N, 3) ``[x_m, y_m, theta_rad]`` where a perception source publishes them
            (the simulated OM-Y does; a real rig needs a tracker), else None.
    """

    table: np.ndarray
    wrist: np.ndarray
    ee_pose: np.ndarray
    joints: np.ndarray
    stamps: Mapping[str, float] = field(default_factory=dict)
    object_poses: np.ndarray | None = None

    def ages(self, now: float) -> dict[str, float]:
        """Seconds since each part arrived (inf for a part never received)."""
        return {k: now - self.stamps[k] if k in self.stamps else math.inf for k in STREAMS}


@runtime_checkable
class RobotBackend(Protocol):
    """A robot the policy can drive (see the module docstring)."""

    def observe(self) -> Observation:
        """The latest measurement (raises :class:`RobotError` if none has arrived yet)."""
        ...

    def solve(self, pose: np.ndarray, joints: np.ndarray) -> np.ndarray | None:
        """Joint targets (7,) for EE ``pose`` seeded with ``joints`` (IK), None where IK fails."""
        ...

    def command_joints(self, joints: np.ndarray) -> None:
        """Send joint targets (7,), rad."""
        ...

    def command(self, pose: np.ndarray) -> bool:
        """Send EE ``pose``: IK from the measured joints, then :meth:`command_joints`; False (nothing
        sent) where IK fails. Unchecked: the policy's commands go through the safety layer."""
        ...

    def hold(self) -> None:
        """Keep the arm where it is (command the measured joints)."""
        ...

    def stop(self) -> None:
        """Hold, then send nothing more (the end of a session)."""
        ...

    def close(self) -> None:
        """Release the connection."""
        ...
