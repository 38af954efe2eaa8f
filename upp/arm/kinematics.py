"""Kinematics of the ROBOTIS OpenManipulator-Y (OM-Y), written from its published link offsets.

The chain (all link rpy are zero in the URDF, so every joint frame is parallel to its parent's
at q = 0): ``link0`` (the base, on the table) -> ``joint1`` about z at (0, 0, 0.1715) -> ``joint2``
about y at (0, -0.1215, 0) -> ``joint3`` about y at (0, 0, 0.247) -> ``joint4`` about y at
(0, 0.1215, 0.2195) -> ``joint5`` about z at (0, -0.113, 0) -> ``joint6`` about y at
(0, 0, 0.1155) -> ``end_effector_link`` at (0, -0.244, 0) in link6's axes (between the fingertips).

Frames (docs/arm.md): everything here is in the robot base frame ``link0`` (z up). Its pose in
upp's world/table frame is a translation (``base_to_world``): zero on the rig, ``SIM_BASE_POS_M``
in the simulator. Pushing keeps the
tool pointing down with yaw about world z free: the rig's target rotation of ``end_effector_link``
is ``Rz(yaw) @ R0``. upp's EE frame (the floating gripper's: z up, jaw opening along y) is the same
point rotated by ``R0.T``: ``R_upp = R_eelink @ R0.T``, so both yaws agree (:func:`upp_rotation`).

Units: metres and radians. Nothing here imports MuJoCo (the IK and the tests use it alone).
"""

from __future__ import annotations

import numpy as np

ARM_JOINTS: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
GRIPPER_JOINT = "rh_r1_joint"
JOINT_NAMES: tuple[str, ...] = (*ARM_JOINTS, GRIPPER_JOINT)
"""The robot's joint order (``/joint_states`` is reordered to it by name)."""

JOINT_OFFSETS_M = np.array(
    [
        [0.0, 0.0, 0.1715],
        [0.0, -0.1215, 0.0],
        [0.0, 0.0, 0.247],
        [0.0, 0.1215, 0.2195],
        [0.0, -0.113, 0.0],
        [0.0, 0.0, 0.1155],
    ]
)
"""(6, 3) position of joint i's frame in its parent link's frame (link0 for joint1)."""
JOINT_AXES = np.array(
    [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]
)
"""(6, 3) joint axes in their own frames."""
EE_OFFSET_M = np.array([0.0, -0.244, 0.0])
"""``end_effector_link`` in link6's frame."""

TWO_PI = 2.0 * np.pi
JOINT_LOWER_RAD = np.array([-TWO_PI, -TWO_PI, -2.617994, -TWO_PI, -TWO_PI, -TWO_PI])
JOINT_UPPER_RAD = np.array([TWO_PI, TWO_PI, 2.617994, TWO_PI, TWO_PI, TWO_PI])
GRIPPER_RANGE_RAD = (0.0, 1.1)
"""``rh_r1_joint`` range (the URDF says 0-1.135; the rig's teleoperation clipped it to [0, 1])."""
EFFORT_LIMIT_NM = np.array([61.4, 61.4, 31.7, 31.7, 31.7, 31.7])
"""Motor torque limits: joints 1-2 DY-80, joints 3-6 DY-70."""

R0 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Tool-down rotation of ``end_effector_link`` at yaw 0: its z -> world +x, y -> world +z (the
tool points along its -y, down), x -> world +y (the jaw's opening axis)."""

Q_PUSH_START = np.array([-0.1384, -0.1842, 2.5872, -0.8322, 1.5707, 0.0])
"""The rig's push start pose: ``end_effector_link`` at (0.200, -0.142, 0.008) m, yaw -7.9 deg."""
PUSH_START_POS_M = np.array([0.200, -0.142, 0.008])

Q_SIM_HOME = np.array([0.386, -0.185, 2.082, -0.326, 1.571, -0.386])
"""The simulated arm's home and IK seed: EE (0.30, 0.00, 0.008) m in the world, yaw 0, tool down, for
the base at ``SIM_BASE_POS_M`` (the rig's push branch: elbow up, wrist out, ``joint5`` = +pi/2)."""

SIM_BASE_POS_M = (0.0, 0.0, -0.092)
"""Where the simulated arm's base (``link0``) sits in upp's world/table frame: 92 mm below the table
top at the origin, axes parallel to the world's (a pure translation; on the real rig the base stands
on the table, (0, 0, 0)). Why: at the push height with the tool down, one IK branch of the OM-Y
reaches an annulus around its base; on the table it misses everything within about 0.24 m of the
base (``joint3`` stops at 150 degrees), which is where upp's scenes start the gripper (x 0.16-0.19 m).
92 mm lower, the rig's push branch covers the whole workspace box x 0.15-0.45, y -0.30..0.30 m
(radius 0.15-0.54 m, reach 0.11-0.565 m at that height) from one seed (docs/arm.md)."""


def rot_z(angle_rad: float) -> np.ndarray:
    """Rotation (3, 3) about z."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _axis_rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rotation (3, 3) about a unit coordinate axis (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle_rad) * k + (1.0 - np.cos(angle_rad)) * (k @ k)


def check_q6(q6: np.ndarray) -> np.ndarray:
    """``q6`` as a float64 (6,) array; ValueError for another shape or a non-finite value."""
    q = np.asarray(q6, dtype=np.float64)
    if q.shape != (6,) or not np.all(np.isfinite(q)):
        raise ValueError(f"arm joints must be 6 finite angles (rad) {list(ARM_JOINTS)}, got {q6!r}")
    return q


def joint_frames(q6: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(origins (6, 3), world axes (6, 3), ee position (3,), ee rotation (3, 3)) in the base frame."""
    q = check_q6(q6)
    rot, pos = np.eye(3), np.zeros(3)
    origins, axes = np.empty((6, 3)), np.empty((6, 3))
    for i in range(6):
        pos = pos + rot @ JOINT_OFFSETS_M[i]
        origins[i], axes[i] = pos, rot @ JOINT_AXES[i]
        rot = rot @ _axis_rotation(JOINT_AXES[i], q[i])
    return origins, axes, pos + rot @ EE_OFFSET_M, rot


def forward(q6: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose of ``end_effector_link`` in the robot base frame: (position (3,) m, rotation (3, 3))."""
    _, _, pos, rot = joint_frames(q6)
    return pos, rot


def jacobian(q6: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(geometric Jacobian (6, 6): rows linear then angular velocity of ``end_effector_link`` in the
    base frame, ee position (3,), ee rotation (3, 3)) at ``q6``."""
    origins, axes, pos, rot = joint_frames(q6)
    jac = np.vstack([np.cross(axes, pos - origins).T, axes.T])
    return jac, pos, rot


def tool_down_rotation(yaw_rad: float) -> np.ndarray:
    """The pushing target rotation of ``end_effector_link``: ``Rz(yaw) @ R0``."""
    return rot_z(yaw_rad) @ R0


def upp_rotation(ee_link_rot: np.ndarray) -> np.ndarray:
    """upp's EE-frame rotation (z up at tool down) of an ``end_effector_link`` rotation."""
    return np.asarray(ee_link_rot, dtype=np.float64) @ R0.T


def base_to_world(pos_base_m: np.ndarray, base_pos_m: tuple[float, float, float]) -> np.ndarray:
    """A point (..., 3) of the robot base frame in upp's world frame (the base at ``base_pos_m``)."""
    return np.asarray(pos_base_m, dtype=np.float64) + np.asarray(base_pos_m, dtype=np.float64)


def world_to_base(pos_world_m: np.ndarray, base_pos_m: tuple[float, float, float]) -> np.ndarray:
    """A point (..., 3) of upp's world frame in the robot base frame (the base at ``base_pos_m``)."""
    return np.asarray(pos_world_m, dtype=np.float64) - np.asarray(base_pos_m, dtype=np.float64)
