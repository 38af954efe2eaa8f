"""The ROS 2 messages of the OM-Y rig as rosbridge JSON (dicts), built and parsed in one place.

Both sides use these: the OM-Y backend (parses JointState, CompressedImage, PoseArray; builds
JointTrajectory) and the simulated OM-Y server (the reverse). rosbridge sends ``uint8[]`` fields as
base64 strings; ROS 2 times are ``{"sec", "nanosec"}``; quaternions at the ROS boundary are
x-first (``[x, y, z, w]``), upp's are w-first: converted here, nowhere else.
"""

from __future__ import annotations

import base64
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np

JOINT_STATE = "sensor_msgs/msg/JointState"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
POSE_ARRAY = "geometry_msgs/msg/PoseArray"


class MessageError(ValueError):
    """A message that does not have the fields or values the rig's topics carry."""


def ros_time(t_s: float | None = None) -> dict[str, int]:
    """A ROS 2 time (``builtin_interfaces/Time``) of ``t_s`` seconds (default: now, wall clock)."""
    t_s = time.time() if t_s is None else float(t_s)
    sec = math.floor(t_s)
    return {"sec": int(sec), "nanosec": round((t_s - sec) * 1e9) % 1_000_000_000}


def seconds(t: Mapping[str, Any]) -> float:
    """Seconds of a ROS time or duration (ROS 2 ``sec``/``nanosec`` or ROS 1 ``secs``/``nsecs``)."""
    try:
        if "sec" in t:
            return float(t["sec"]) + 1e-9 * float(t.get("nanosec", 0))
        return float(t["secs"]) + 1e-9 * float(t.get("nsecs", 0))
    except (KeyError, TypeError, ValueError) as err:
        raise MessageError(f"not a ROS time: {t!r}") from err


def header(frame_id: str = "", t_s: float | None = None) -> dict[str, Any]:
    return {"stamp": ros_time(t_s), "frame_id": frame_id}


# ------------------------------------------------------------------------------------ joints
def joint_state(names: Sequence[str], positions: np.ndarray, t_s: float | None = None) -> dict[str, Any]:
    """A ``sensor_msgs/JointState`` with positions only."""
    return {
        "header": header("", t_s),
        "name": list(names),
        "position": [float(v) for v in positions],
        "velocity": [],
        "effort": [],
    }


def parse_joint_state(msg: Mapping[str, Any], names: Sequence[str]) -> np.ndarray:
    """The positions (len(names),) float64 of ``names`` (in that order) from a JointState, which
    may list them in any order and carry others."""
    try:
        index = {str(n): i for i, n in enumerate(msg["name"])}
        position = msg["position"]
        out = np.array([float(position[index[n]]) for n in names], dtype=np.float64)
    except KeyError as err:
        have = list(msg.get("name", [])) if isinstance(msg, Mapping) else msg
        raise MessageError(f"JointState lacks joint {err}; it names {have}, expected {list(names)}") from None
    except (TypeError, ValueError, IndexError) as err:
        raise MessageError(f"malformed JointState ({err}): {str(msg)[:200]}") from None
    if not np.isfinite(out).all():
        raise MessageError(f"JointState has non-finite positions {out.tolist()} for {list(names)}")
    return out


def joint_trajectory(names: Sequence[str], positions: np.ndarray, point_time_s: float) -> dict[str, Any]:
    """A 1-point ``trajectory_msgs/JointTrajectory``: reach ``positions`` ``point_time_s`` from now."""
    whole = math.floor(point_time_s)
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},  # zero stamp: start now
        "joint_names": list(names),
        "points": [
            {
                "positions": [float(v) for v in positions],
                "velocities": [],
                "accelerations": [],
                "effort": [],
                "time_from_start": {
                    "sec": int(whole),
                    "nanosec": round((point_time_s - whole) * 1e9),
                },
            }
        ],
    }


def parse_joint_trajectory(msg: Mapping[str, Any]) -> tuple[list[str], np.ndarray, float]:
    """(joint names, final positions, its time_from_start in s) of a JointTrajectory (the last point)."""
    try:
        names = [str(n) for n in msg["joint_names"]]
        point = msg["points"][-1]
        positions = np.array([float(v) for v in point["positions"]], dtype=np.float64)
        duration = seconds(point.get("time_from_start", {"sec": 0}))
    except (KeyError, TypeError, ValueError, IndexError) as err:
        raise MessageError(f"malformed JointTrajectory ({err!r}): {str(msg)[:200]}") from None
    if len(names) != len(positions):
        raise MessageError(f"JointTrajectory names {names} but has {len(positions)} positions")
    if not np.isfinite(positions).all() or not (math.isfinite(duration) and duration >= 0):
        raise MessageError(f"JointTrajectory has non-finite values: {positions.tolist()}, {duration}")
    return names, positions, duration


# ------------------------------------------------------------------------------------ images
def compressed_image(
    rgb: np.ndarray, quality: int = 90, t_s: float | None = None, frame_id: str = ""
) -> dict:
    """A JPEG ``sensor_msgs/CompressedImage`` of an RGB image (H, W, 3) uint8."""
    ok, buf = cv2.imencode(
        ".jpg",
        cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR),
        [cv2.IMWRITE_JPEG_QUALITY, int(quality)],
    )
    if not ok:
        raise MessageError(f"JPEG encoding failed for an image of shape {rgb.shape}")
    return {"header": header(frame_id, t_s), "format": "jpeg", "data": base64.b64encode(buf).decode("ascii")}


def parse_compressed_image(msg: Mapping[str, Any]) -> np.ndarray:
    """The RGB image (H, W, 3) uint8 of a CompressedImage (JPEG or PNG; ``data`` base64 as
    rosbridge sends it, or a list of byte values)."""
    data = msg.get("data") if isinstance(msg, Mapping) else None
    try:
        raw = base64.b64decode(data, validate=True) if isinstance(data, str) else bytes(data)
    except (TypeError, ValueError) as err:
        raise MessageError(f"CompressedImage data is neither base64 nor bytes ({err})") from None
    bgr = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise MessageError(
            f"CompressedImage of format {msg.get('format')!r} ({len(raw)} bytes) does not decode as JPEG/PNG"
        )
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


# ------------------------------------------------------------------------------------ objects
def pose_array(poses_xytheta: np.ndarray, z_m: float = 0.015, t_s: float | None = None) -> dict[str, Any]:
    """A ``geometry_msgs/PoseArray`` of planar object poses (N, 3) ``[x_m, y_m, theta_rad]``."""
    return {
        "header": header("world", t_s),
        "poses": [
            {
                "position": {"x": float(x), "y": float(y), "z": float(z_m)},
                "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(th / 2), "w": math.cos(th / 2)},
            }
            for x, y, th in np.asarray(poses_xytheta, dtype=np.float64).reshape(-1, 3)
        ],
    }


def parse_pose_array(msg: Mapping[str, Any]) -> np.ndarray:
    """Planar poses (N, 3) ``[x_m, y_m, theta_rad]`` (theta: yaw about world z) of a PoseArray."""
    try:
        rows = []
        for p in msg["poses"]:
            pos, q = p["position"], p["orientation"]
            x, y, z, w = (float(q[k]) for k in ("x", "y", "z", "w"))  # x-first at the ROS boundary
            yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            rows.append([float(pos["x"]), float(pos["y"]), yaw])
    except (KeyError, TypeError, ValueError) as err:
        raise MessageError(f"malformed PoseArray ({err!r}): {str(msg)[:200]}") from None
    out = np.array(rows, dtype=np.float64).reshape(-1, 3)
    if not np.isfinite(out).all():
        raise MessageError(f"PoseArray has non-finite poses {out.tolist()}")
    return out
