"""Joint-space OM-Y recordings -> upp's EE-pose convention, written as a new dataset.

A LeRobot recording of the OM-Y (the authors' own: ``observation.state`` and ``action`` in joint
space, ``joint1..joint6`` + gripper) cannot train upp's policies, which read and command the 7-D EE
pose ``[x, y, z, qw, qx, qy, qz]`` in the world (table) frame (docs/conventions.md, Frames). The
conversion runs the arm's forward kinematics (``upp.arm.kinematics.forward``) on every frame's six
arm joints, moves the point from the robot base to the world frame (``base_pos_m``: (0, 0, 0) on
the rig, ``SIM_BASE_POS_M`` in the simulator) and takes upp's EE rotation (``upp_rotation``). The
action is converted the same way (the commanded joints -> the commanded EE pose). Gripper and any
other columns beyond the six arm joints are dropped: pushing keeps the gripper fixed.

    upp-data convert-joints SRC --out DST [--base-pos X Y Z]

The new dataset is written by ``upp.data.derive`` (the source untouched).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from upp import keys
from upp.arm.kinematics import ARM_JOINTS, base_to_world, forward, upp_rotation
from upp.data.derive import derive_dataset
from upp.data.episode import POSE_NAMES
from upp.data.reader import LeRobotReader
from upp.sim.geometry import mat_to_quat

RIG_BASE_POS_M = (0.0, 0.0, 0.0)
"""The real rig's robot base in the world frame (it stands on the table at the origin)."""


def arm_joint_columns(names: Sequence[str] | None, width: int, key: str) -> list[int]:
    """Which of a feature's ``width`` components are ``joint1..joint6``: by name (``joint3``,
    ``joint3_rad``, ``joint3.pos`` ...), else the first six when the feature has no names."""
    if names:
        found = []
        for joint in ARM_JOINTS:
            hits = [i for i, n in enumerate(names) if re.search(rf"\b{joint}(?!\d)", str(n), re.IGNORECASE)]
            if len(hits) != 1:
                raise ValueError(f"{key}: need one component named like {joint!r} among {list(names)}")
            found.append(hits[0])
        return found
    if width < len(ARM_JOINTS):
        raise ValueError(f"{key} has {width} components; the OM-Y has {len(ARM_JOINTS)} arm joints")
    return list(range(len(ARM_JOINTS)))


def ee_poses(joints_rad: np.ndarray, base_pos_m: Sequence[float] = RIG_BASE_POS_M) -> np.ndarray:
    """EE poses (N, 7) float32 ``[x, y, z, qw, qx, qy, qz]`` (world frame) of arm joints (N, 6) rad."""
    joints_rad = np.asarray(joints_rad, np.float64)
    out = np.empty((len(joints_rad), keys.STATE_DIM), np.float32)
    for i, q in enumerate(joints_rad):
        pos, rot = forward(q)
        out[i, :3] = base_to_world(pos, tuple(base_pos_m))
        out[i, 3:] = mat_to_quat(upp_rotation(rot))
    return out


def convert_joint_dataset(
    src: Path,
    dst: Path,
    base_pos_m: Sequence[float] = RIG_BASE_POS_M,
    features: Sequence[str] = (keys.STATE, keys.ACTION),
) -> Path:
    """Write ``dst``: ``src`` with each of ``features`` (joint space) replaced by the EE pose."""
    reader = LeRobotReader(src)
    missing = [k for k in features if k not in reader.features]
    if missing:
        raise ValueError(f"{src} has no {missing}; its features are {sorted(reader.features)}")
    raw = reader.read_columns(list(features))
    columns, specs = {}, {}
    for key in features:
        ft = reader.features[key]
        idx = arm_joint_columns(ft.get("names"), int(np.prod(ft["shape"])), key)
        columns[key] = ee_poses(raw[key][:, idx], base_pos_m)
        specs[key] = {"dtype": "float32", "shape": [keys.STATE_DIM], "names": list(POSE_NAMES)}
    return derive_dataset(src, dst, columns, specs)
