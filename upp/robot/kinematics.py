"""The OM-Y's kinematics in the dataset's pose convention, for the backend's FK and client-side IK.

Wraps :mod:`upp.arm.kinematics` (forward kinematics of ``end_effector_link``) and
:func:`upp.arm.ik.solve` (damped least squares seeded with the measured joints) so that poses are
``[x, y, z, qw, qx, qy, qz]`` in the world frame with the tool down at identity, as the policy
reads and writes them. The IK's own per-solve joint-step limit is off here: the safety layer checks
the joint step (and counts it as such), so a refused step is never confused with a failed solve.
"""

from __future__ import annotations

import math

import numpy as np

from upp.arm import ik
from upp.arm import kinematics as arm
from upp.sim.geometry import mat_to_quat


def yaw_of(quat_wxyz: np.ndarray) -> float:
    """Yaw about world z of a tool-down quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class OmyKinematics:
    """:class:`~upp.robot.omy.ArmKinematics` of the OM-Y (``upp.arm``).

    Args:
        base_pos_m: where the arm's base (``link0``) is in the policy's world frame: the origin on
            the rig (world = robot base, table top z = 0), ``upp.arm.kinematics.SIM_BASE_POS_M``
            for the simulated arm (its base sits below the table top).
        config: the IK solver's settings.
    """

    def __init__(
        self, base_pos_m: tuple[float, float, float] = (0.0, 0.0, 0.0), config: ik.IKConfig | None = None
    ) -> None:
        self.base_pos_m = tuple(float(v) for v in base_pos_m)
        if len(self.base_pos_m) != 3 or not all(math.isfinite(v) for v in self.base_pos_m):
            raise ValueError(f"robot.base_pos_m must be 3 finite numbers (m), got {base_pos_m!r}")
        self.config = config if config is not None else ik.IKConfig()
        self.last: ik.IKResult | None = None

    def fk(self, joints: np.ndarray) -> np.ndarray:
        """EE pose (7,) of the arm joints (6,): position in the world, rotation as upp's quaternion."""
        pos, rot = arm.forward(np.asarray(joints, dtype=np.float64)[:6])
        q = mat_to_quat(arm.upp_rotation(rot))
        q = q if q[0] >= 0 else -q
        return np.concatenate([arm.base_to_world(pos, self.base_pos_m), q])

    def ik(self, pose: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        """Arm joints (6,) for ``pose`` (tool down; its yaw), seeded with ``seed``; None if unsolved."""
        pose = np.asarray(pose, dtype=np.float64)
        target = arm.world_to_base(pose[:3], self.base_pos_m)
        self.last = ik.solve(
            target,
            yaw_of(pose[3:]),
            np.asarray(seed, dtype=np.float64)[:6],
            self.config,
            max_joint_step_rad=None,
        )
        return self.last.q.copy() if self.last.ok else None
