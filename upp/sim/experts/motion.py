"""Smooth end-effector motion: a planar pose tracker with bounded speed and acceleration.

Human operators move the leader arm smoothly; a policy learns such demonstrations far more easily
than bang-bang waypoint jumps. Every expert therefore sends its desired pose through
:class:`SmoothTracker`, which advances the commanded pose by one control period with
|v| <= max speed, |dv/dt| <= max acceleration, and brakes so that it can stop at the target
(v <= sqrt(2 a d)). The same rule applies to the yaw about the vertical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upp.sim.geometry import wrap_angle


@dataclass(frozen=True)
class MotionLimits:
    """Bounds on the commanded end-effector motion (SI units)."""

    max_speed_m_s: float = 0.10
    max_accel_m_s2: float = 0.40
    max_yaw_rate_rad_s: float = 1.2
    max_yaw_accel_rad_s2: float = 4.0
    dt_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("max_speed_m_s", "max_accel_m_s2", "max_yaw_rate_rad_s", "max_yaw_accel_rad_s2", "dt_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"MotionLimits.{name} must be a positive finite number, got {v!r}")


def _limited_velocity(
    error: np.ndarray, velocity: np.ndarray, v_max: float, a_max: float, dt: float
) -> np.ndarray:
    """Next velocity that heads along ``error`` (target - current), capped in speed, rate of change,
    stopping distance and one-step overshoot."""
    dist = float(np.linalg.norm(error))
    if dist < 1e-9:
        v_des = np.zeros_like(error)
    else:
        # Brake so that the remaining distance suffices to stop: v^2 <= 2 a d (with a discrete-time
        # allowance of one period), and never more than the whole error in one step.
        v_stop = math.sqrt(2.0 * a_max * dist) - 0.5 * a_max * dt
        speed = max(0.0, min(v_max, v_stop, dist / dt))
        v_des = error / dist * speed
    dv = v_des - velocity
    dv_norm = float(np.linalg.norm(dv))
    if dv_norm > a_max * dt:
        dv *= a_max * dt / dv_norm
    return velocity + dv


class SmoothTracker:
    """Commanded planar EE pose ``(xy_m, yaw_rad)`` that follows a moving target smoothly.

    ``step`` returns the next command; ``sync`` snaps the command to a measured pose (at reset,
    or when the env reports that it clipped the command).
    """

    def __init__(self, limits: MotionLimits, xy_m: np.ndarray, yaw_rad: float) -> None:
        self.limits = limits
        self.sync(xy_m, yaw_rad)

    def sync(self, xy_m: np.ndarray, yaw_rad: float, keep_velocity: bool = False) -> None:
        xy = np.asarray(xy_m, dtype=np.float64).reshape(2)
        if not np.all(np.isfinite(xy)) or not math.isfinite(yaw_rad):
            raise ValueError(f"tracker pose must be finite, got xy={xy.tolist()} yaw={yaw_rad!r}")
        self.xy = xy.copy()
        self.yaw = float(yaw_rad)
        if not keep_velocity:
            self.vel = np.zeros(2)
            self.yaw_rate = 0.0

    @property
    def speed_m_s(self) -> float:
        return float(np.linalg.norm(self.vel))

    def step(
        self, target_xy_m: np.ndarray, target_yaw_rad: float, max_speed_m_s: float | None = None
    ) -> tuple[np.ndarray, float]:
        """Advance one control period toward the target; returns the new ``(xy_m (2,), yaw_rad)``.

        ``max_speed_m_s`` lowers the speed bound for this step (e.g. slow, careful contact).
        """
        lim = self.limits
        v_max = lim.max_speed_m_s if max_speed_m_s is None else min(lim.max_speed_m_s, max_speed_m_s)
        err = np.asarray(target_xy_m, dtype=np.float64).reshape(2) - self.xy
        self.vel = _limited_velocity(err, self.vel, v_max, lim.max_accel_m_s2, lim.dt_s)
        self.xy = self.xy + self.vel * lim.dt_s
        yaw_err = np.array([float(wrap_angle(target_yaw_rad - self.yaw))])
        self.yaw_rate = float(
            _limited_velocity(
                yaw_err,
                np.array([self.yaw_rate]),
                lim.max_yaw_rate_rad_s,
                lim.max_yaw_accel_rad_s2,
                lim.dt_s,
            )[0]
        )
        self.yaw = self.yaw + self.yaw_rate * lim.dt_s
        return self.xy.copy(), self.yaw
