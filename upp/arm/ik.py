"""Inverse kinematics of the OM-Y for pushing: EE point (x, y, z) and yaw, tool down -> 6 joints.

Damped least squares (Levenberg-Marquardt style, as the rig's own client-side IK) on the analytic
geometric Jacobian of ``upp.arm.kinematics``, seeded with the current joints:
``dq = J^T (J J^T + lambda^2 I)^-1 e`` with ``e`` the position error and the rotation error
(axis-angle of ``R_target R^T``, weighted by ``rot_weight_m``), each iteration's step capped at
``max_iter_step_rad``, the joints clipped to their limits after every iteration.

A 6-joint, 6-constraint problem near one seed needs no QP solver: the whole solve is numpy on
6 x 6 matrices (well under a millisecond, ``scripts/bench_arm_ik.py``), so ``mink`` (a QP per
iteration, an extra dependency) would buy nothing here.

A solve fails (``ok`` False, ``q`` = the seed, so a caller that commands ``q`` holds) when it does
not converge to ``tol_pos_m`` / ``tol_rot_rad``, or when its solution moves some joint by more than
``max_joint_step_rad`` from the seed (a per-tick limit: a large jump means another IK branch).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upp import validate
from upp.arm.kinematics import JOINT_LOWER_RAD, JOINT_UPPER_RAD, check_q6, jacobian, tool_down_rotation


@dataclass(frozen=True)
class IKConfig:
    """Solver settings (defaults measured by ``scripts/bench_arm_ik.py``, docs/arm.md).

    - ``max_iters``: iterations per solve; ``tol_pos_m`` 0.1 mm and ``tol_rot_rad`` 1 mrad: converged.
    - ``damping``: lambda of the damped least squares (in the units of the weighted error).
    - ``rot_weight_m``: metres that one radian of rotation error counts as.
    - ``max_iter_step_rad``: largest joint change of one iteration (keeps the linearisation honest).
    - ``max_joint_step_rad``: largest joint change of a whole solve from its seed (None: no limit,
      for a solve from a far seed, e.g. at reset). The rig rejected solutions beyond pi / 10.
    """

    max_iters: int = 100
    tol_pos_m: float = 1e-4
    tol_rot_rad: float = 1e-3
    damping: float = 1e-3
    rot_weight_m: float = 0.2
    max_iter_step_rad: float = 0.2
    max_joint_step_rad: float | None = math.pi / 10

    def __post_init__(self) -> None:
        validate.integer("ik.max_iters", self.max_iters, 1)
        for name in ("tol_pos_m", "tol_rot_rad", "damping", "rot_weight_m", "max_iter_step_rad"):
            validate.number(f"ik.{name}", getattr(self, name), positive=True)
        if self.max_joint_step_rad is not None:
            validate.number("ik.max_joint_step_rad", self.max_joint_step_rad, positive=True)


@dataclass(frozen=True)
class IKResult:
    """One solve: joints ``q`` (6,) rad (the seed when ``ok`` is False), whether it succeeded, the
    remaining errors of ``q`` (position m, rotation rad), the iterations used, and why it failed
    (``""``, ``"not_converged"`` or ``"joint_step"``)."""

    q: np.ndarray
    ok: bool
    pos_err_m: float
    rot_err_rad: float
    iters: int
    reason: str = ""


def rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Axis-angle vector (3,) (world frame) rotating ``current`` onto ``target``."""
    r = target @ current.T
    cos = float(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))
    vee = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    angle = math.acos(cos)
    if angle < 1e-9:
        return vee / 2.0
    if math.pi - angle < 1e-6:  # half turn: the axis from the symmetric part
        axis = np.sqrt(np.clip((np.diag(r) + 1.0) / 2.0, 0.0, None))
        signs = np.sign(np.array([r[0, 1] + r[1, 0], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1]]))
        axis[1] *= 1.0 if signs[0] >= 0 else -1.0
        axis[2] *= 1.0 if signs[1] >= 0 else -1.0
        return angle * axis / np.linalg.norm(axis)
    return angle / (2.0 * math.sin(angle)) * vee


def _check_target(target_pos: np.ndarray, yaw: float) -> tuple[np.ndarray, float]:
    p = np.asarray(target_pos, dtype=np.float64)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"IK target_pos must be 3 finite numbers (m), got {target_pos!r}")
    if not math.isfinite(float(yaw)):
        raise ValueError(f"IK yaw must be a finite angle (rad), got {yaw!r}")
    return p, float(yaw)


def solve(
    target_pos: np.ndarray,
    yaw: float,
    q_seed: np.ndarray,
    config: IKConfig | None = None,
    *,
    max_joint_step_rad: float | str | None = "config",
) -> IKResult:
    """Joints putting ``end_effector_link`` at ``target_pos`` (base frame, m) with the tool down at
    ``yaw`` (rad), starting from ``q_seed`` (6,). ``max_joint_step_rad`` overrides the config's
    per-solve step limit (None: unlimited)."""
    cfg = config or IKConfig()
    p_t, yaw = _check_target(target_pos, yaw)
    seed = check_q6(q_seed)
    limit = cfg.max_joint_step_rad if max_joint_step_rad == "config" else max_joint_step_rad
    r_t = tool_down_rotation(yaw)
    q = np.clip(seed, JOINT_LOWER_RAD, JOINT_UPPER_RAD)
    w = cfg.rot_weight_m
    lam2 = cfg.damping**2 * np.eye(6)
    pos_err = rot_err = math.inf
    iters = 0
    for iters in range(cfg.max_iters + 1):
        jac, p, r = jacobian(q)
        e_pos, e_rot = p_t - p, rotation_error(r_t, r)
        pos_err, rot_err = float(np.linalg.norm(e_pos)), float(np.linalg.norm(e_rot))
        if (pos_err < cfg.tol_pos_m and rot_err < cfg.tol_rot_rad) or iters == cfg.max_iters:
            break
        jw = jac.copy()
        jw[3:] *= w
        e = np.concatenate([e_pos, w * e_rot])
        dq = jw.T @ np.linalg.solve(jw @ jw.T + lam2, e)
        biggest = float(np.max(np.abs(dq)))
        if biggest > cfg.max_iter_step_rad:
            dq *= cfg.max_iter_step_rad / biggest
        q = np.clip(q + dq, JOINT_LOWER_RAD, JOINT_UPPER_RAD)
    if not (pos_err < cfg.tol_pos_m and rot_err < cfg.tol_rot_rad):
        return IKResult(seed.copy(), False, pos_err, rot_err, iters, "not_converged")
    if limit is not None and float(np.max(np.abs(q - seed))) > limit:
        return IKResult(seed.copy(), False, pos_err, rot_err, iters, "joint_step")
    return IKResult(q, True, pos_err, rot_err, iters)
