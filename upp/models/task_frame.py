"""The task frame of a prompt: the policy's poses and actions seen from the prompted object.

Why: pushing on a table is (nearly) invariant to where on the table the task lies and which way it
points: "push this block 20 cm that way" asks for the same motion, turned and shifted, anywhere in
the workspace. A policy that reads world-frame poses must learn that invariance from its
demonstrations, one direction at a time. In the task frame the prompt fixes the axes, so every
demonstration of a skill teaches the same motion:

- origin at P1, the table point under u1 (the prompted object);
- x axis along P1 -> P2 (displacement: towards the goal point; grouping: towards the target
  object; singulation: the prompt's direction, P2 being a tenth of the image along it from u1);
- z up, as the world's.

The pusher's jaw looks the same turned by pi (``upp.sim.experts.contact.closest_equivalent_yaw``:
the experts choose between the two), so the frame keeps the EE yaw modulo pi, as the doubled angle
``(cos 2 psi, sin 2 psi)`` in the quaternion's w and z slots (x and y slots zero): continuous, and
without the choice between psi and psi + pi that depends on the world, not on the task. Decoding
turns each action back to the world yaw nearest the one before it (the current EE yaw for the
first action of a chunk), as the experts do.

A frame is a tensor ``(B, 4)``: ``[origin_x_m, origin_y_m, cos phi, sin phi]`` with phi the x axis'
world yaw. Coincident prompt points (no direction) give phi = 0.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from upp import keys

_MIN_LENGTH_M = 1e-6
_XY = slice(0, 2)


def frame_from_points(p1: Tensor, p2: Tensor) -> Tensor:
    """Task frames ``(B, 4)`` from table points ``p1``, ``p2`` (B, 2) in m (x axis along p1 -> p2)."""
    if p1.shape != p2.shape or p1.dim() != 2 or p1.shape[-1] != 2:
        raise ValueError(f"p1 and p2 must both be (B, 2), got {tuple(p1.shape)} and {tuple(p2.shape)}")
    d = p2 - p1
    length = d.norm(dim=-1, keepdim=True)
    ok = length > _MIN_LENGTH_M
    unit = torch.where(
        ok, d / length.clamp_min(_MIN_LENGTH_M), torch.tensor([1.0, 0.0], dtype=d.dtype, device=d.device)
    )
    return torch.cat([p1, unit], dim=-1)


def _cos_sin(frame: Tensor, like: Tensor) -> tuple[Tensor, Tensor]:
    """cos phi, sin phi of ``frame`` (B, 4) shaped to broadcast against ``like`` (B, ..., 2)."""
    shape = (frame.shape[0],) + (1,) * (like.dim() - 2)
    return frame[:, 2].reshape(shape), frame[:, 3].reshape(shape)


def rotate_into(vec: Tensor, frame: Tensor) -> Tensor:
    """World vectors ``vec`` (B, ..., 2) in the axes of ``frame`` (rotation by -phi)."""
    c, s = _cos_sin(frame, vec)
    x, y = vec[..., 0], vec[..., 1]
    return torch.stack([c * x + s * y, -s * x + c * y], dim=-1)


def rotate_out(vec: Tensor, frame: Tensor) -> Tensor:
    """Inverse of :func:`rotate_into`: task-frame vectors back in world axes."""
    c, s = _cos_sin(frame, vec)
    x, y = vec[..., 0], vec[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y], dim=-1)


def frame_yaw(frame: Tensor) -> Tensor:
    """phi (B,), the world yaw of each frame's x axis."""
    return torch.atan2(frame[:, 3], frame[:, 2])


def quat_yaw(pose: Tensor) -> Tensor:
    """World yaw (...,) of poses (..., 7) whose rotation is about z (w-first quaternion)."""
    return 2.0 * torch.atan2(pose[..., 6], pose[..., 3])


def _doubled(yaw: Tensor) -> Tensor:
    """(..., 4) quaternion slots [cos 2 psi, 0, 0, sin 2 psi]."""
    zero = torch.zeros_like(yaw)
    return torch.stack([torch.cos(2 * yaw), zero, zero, torch.sin(2 * yaw)], dim=-1)


def _local_yaw(pose: Tensor, frame: Tensor) -> Tensor:
    phi = frame_yaw(frame).reshape((frame.shape[0],) + (1,) * (pose.dim() - 2))
    return quat_yaw(pose) - phi


def pose_into(pose: Tensor, frame: Tensor) -> Tensor:
    """World EE poses (B, T, 7) -> task-frame poses: position about the origin in the frame's axes,
    z unchanged, the yaw modulo pi as the doubled angle (module doc)."""
    xy = rotate_into(pose[..., _XY] - frame[:, None, :2], frame)
    return torch.cat([xy, pose[..., 2:3], _doubled(_local_yaw(pose, frame))], dim=-1)


def chunk_into(actions: Tensor, now: Tensor, frame: Tensor) -> Tensor:
    """World action chunks (B, T, 7) -> task-frame chunks relative to the current EE pose ``now``
    (B, 7): position offsets from ``now`` in the frame's axes, z offset, doubled local yaw."""
    p = keys.POSITION_DIMS
    offset = actions[..., :p] - now[:, None, :p]
    xy = rotate_into(offset[..., _XY], frame)
    return torch.cat([xy, offset[..., 2:3], _doubled(_local_yaw(actions, frame))], dim=-1)


def chunk_out(chunk: Tensor, now: Tensor, frame: Tensor) -> Tensor:
    """Inverse of :func:`chunk_into` up to the jaw's pi symmetry: world EE poses (B, T, 7) with unit
    yaw quaternions, each yaw the one of psi, psi + pi nearest the previous action's (the first
    action's nearest the yaw of ``now``)."""
    xy = now[:, None, :2] + rotate_out(chunk[..., _XY], frame)
    z = now[:, None, 2:3] + chunk[..., 2:3]
    local = 0.5 * torch.atan2(chunk[..., 6], chunk[..., 3])  # psi' modulo pi, (B, T)
    yaw = local + frame_yaw(frame)[:, None]
    reference = quat_yaw(now)  # (B,)
    steps = []
    for k in range(chunk.shape[1]):  # unrolled in the traced export (T_pred is fixed)
        step = yaw[:, k] + math.pi * torch.round((reference - yaw[:, k]) / math.pi)
        steps.append(step)
        reference = step
    yaw = torch.stack(steps, dim=1)
    zero = torch.zeros_like(yaw)
    quat = torch.stack([torch.cos(yaw / 2), zero, zero, torch.sin(yaw / 2)], dim=-1)
    return torch.cat([xy, z, quat], dim=-1)


def task_frame_stats(stats: dict[str, Tensor], about_origin: bool) -> dict[str, Tensor]:
    """Min / max of a pose key's world statistics turned into ranges that hold in any task frame.

    A rotation keeps a vector's length, not its components: the xy range becomes a centred square
    that holds every rotation of the world box (``about_origin``: vectors already relative, e.g.
    chunk offsets, whose box is turned about 0; otherwise positions relative to a point of the
    same box, up to its diagonal). The doubled-angle slots span [-1, 1]; the x and y slots are 0.
    z keeps its range.
    """
    lo = torch.as_tensor(stats["min"], dtype=torch.float32).clone()
    hi = torch.as_tensor(stats["max"], dtype=torch.float32).clone()
    reach = torch.maximum(lo[_XY].abs(), hi[_XY].abs()).norm() if about_origin else (hi[_XY] - lo[_XY]).norm()
    lo[_XY], hi[_XY] = -reach, reach
    lo[3], hi[3], lo[6], hi[6] = -1.0, 1.0, -1.0, 1.0
    lo[4:6], hi[4:6] = 0.0, 0.0
    return {"min": lo, "max": hi}
