"""The motion guard: every pose a policy commands passes it before any consumer gets it.

A policy's chunk is a list of 7-D EE poses ``[x, y, z, qw, qx, qy, qz]`` (world frame, metres).
Whatever reads them (the simulator, the exported-policy runner, a robot backend) gets them through
:class:`MotionGuard`, configured once (:class:`GuardConfig`, Hydra group ``conf/guard``):

- a pose with a NaN or inf is **rejected**: the guard holds (it commands the reference pose);
- x, y are clipped to the workspace box, z to ``[z_min_m, z_max_m]`` (the floor above the table);
- the step from the previous command (the measured pose on the first tick) is limited to
  ``max_step_m`` in the plane and ``max_yaw_step_rad`` about the vertical;
- the orientation is normalized and projected onto "tool down, yaw only", as pushing is planar.

Every intervention is counted (:meth:`MotionGuard.report`), so that evaluations and deploy logs
say how often the guard acted. The limits are safety bounds, looser than the simulator's own
tracking limits (2 cm and 0.2 rad per 10 Hz tick), so that in normal operation the guard changes
nothing and an intervention always means the policy asked for something unsafe.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

EVENTS: tuple[str, ...] = (
    "rejected_nonfinite",
    "clipped_workspace",
    "clipped_z",
    "clipped_step",
    "clipped_yaw_step",
    "projected_tilt",
)
"""What the guard counts; ``ticks`` counts every pose it saw."""


def _pair(name: str, value: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"guard.{name} must be two numbers (min, max), got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"guard.{name} must be finite with min < max, got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class GuardConfig:
    """Limits of the motion guard (defaults: the reference rig's teleoperation box)."""

    workspace_x_m: tuple[float, float] = (0.15, 0.45)
    workspace_y_m: tuple[float, float] = (-0.30, 0.30)
    z_m: tuple[float, float] = (0.005, 0.08)
    max_step_m: float = 0.05
    max_yaw_step_rad: float = 0.5
    max_tilt_rad: float = math.radians(1.0)
    """Tilt of the tool axis from vertical above which a projection counts as an intervention."""

    def __post_init__(self) -> None:
        for name in ("workspace_x_m", "workspace_y_m", "z_m"):
            object.__setattr__(self, name, _pair(name, getattr(self, name)))
        for name in ("max_step_m", "max_yaw_step_rad", "max_tilt_rad"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"guard.{name} must be a positive number, got {v!r}")


def _yaw_of(q: np.ndarray) -> tuple[float, float]:
    """(yaw about world z, tilt of the tool axis from vertical) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    tilt = math.acos(float(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return yaw, tilt


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class MotionGuard:
    """Makes every commanded EE pose finite, in the box, tool down and a bounded step away.

    One guard serves one stream of commands (one robot, one env slot); :meth:`reset` starts a new
    episode from the measured pose.
    """

    def __init__(self, config: GuardConfig | None = None) -> None:
        self.config = config if config is not None else GuardConfig()
        self.counts: Counter[str] = Counter()
        self._last: np.ndarray | None = None  # (x, y, z, yaw) of the previous command

    def reset(self) -> None:
        """New episode: forget the previous command and the counts."""
        self.counts = Counter()
        self._last = None

    def rebase(self) -> None:
        """The last command was not executed (a robot held instead): measure the next step from
        the measured pose again, as on the first tick; the counts stay."""
        self._last = None

    def report(self) -> dict[str, int]:
        """``ticks`` and the count of every event in :data:`EVENTS` since :meth:`reset`."""
        return {"ticks": self.counts["ticks"], **{e: self.counts[e] for e in EVENTS}}

    def __call__(self, action: np.ndarray, current: np.ndarray) -> np.ndarray:
        """The safe 7-D pose for ``action`` given the measured pose ``current`` (both 7-D)."""
        cfg = self.config
        self.counts["ticks"] += 1
        current = np.asarray(current, dtype=np.float64).reshape(-1)
        if current.shape != (7,) or not np.isfinite(current).all():
            raise ValueError(f"the measured EE pose must be 7 finite numbers, got {current!r}")
        if self._last is None:
            yaw, _ = _yaw_of(current[3:] / max(np.linalg.norm(current[3:]), 1e-12))
            held = np.array([*current[:3], yaw])
            self._last = self._clip_box(held, count=False)
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        scale = float(np.abs(a[3:]).max()) if a.shape == (7,) and np.isfinite(a).all() else 0.0
        if not scale > 1e-9:  # not 7 finite numbers, or no rotation at all
            self.counts["rejected_nonfinite"] += 1
            return self._pose(self._last)
        q = a[3:] / scale  # scaled first: a huge quaternion must not overflow its norm
        unit = q / np.linalg.norm(q)
        norm = scale * float(np.linalg.norm(q))
        before = sum(self.counts[e] for e in EVENTS)
        yaw, tilt = _yaw_of(unit)
        if tilt > cfg.max_tilt_rad:
            self.counts["projected_tilt"] += 1
        target = self._clip_box(np.array([a[0], a[1], a[2], yaw]), count=True)
        step = target[:2] - self._last[:2]
        dist = float(np.hypot(*step))
        if dist > cfg.max_step_m:
            self.counts["clipped_step"] += 1
            target[:2] = self._last[:2] + step * (cfg.max_step_m / dist)
        dyaw = _wrap(target[3] - self._last[3])
        if abs(dyaw) > cfg.max_yaw_step_rad:
            self.counts["clipped_yaw_step"] += 1
            target[3] = _wrap(self._last[3] + math.copysign(cfg.max_yaw_step_rad, dyaw))
        self._last = target
        if sum(self.counts[e] for e in EVENTS) == before and abs(norm - 1.0) < 1e-3:
            return a  # nothing to correct: the policy's own numbers go through unchanged
        return self._pose(target)

    def _clip_box(self, p: np.ndarray, count: bool) -> np.ndarray:
        cfg = self.config
        out = p.copy()
        out[0] = np.clip(p[0], *cfg.workspace_x_m)
        out[1] = np.clip(p[1], *cfg.workspace_y_m)
        out[2] = np.clip(p[2], *cfg.z_m)
        if count and (out[0] != p[0] or out[1] != p[1]):
            self.counts["clipped_workspace"] += 1
        if count and out[2] != p[2]:
            self.counts["clipped_z"] += 1
        return out

    @staticmethod
    def _pose(p: np.ndarray) -> np.ndarray:
        """(x, y, z, yaw) -> [x, y, z, qw, 0, 0, qz]: the tool down, turned by yaw about z."""
        half = 0.5 * float(p[3])
        return np.array([p[0], p[1], p[2], math.cos(half), 0.0, 0.0, math.sin(half)])


def total_report(reports: list[dict[str, int]]) -> dict[str, int]:
    """The sum of several :meth:`MotionGuard.report` results (e.g. over an evaluation)."""
    total: Counter[str] = Counter()
    for r in reports:
        total.update(r)
    return {"ticks": total["ticks"], **{e: total[e] for e in EVENTS}}


def guard_config_dict(config: GuardConfig) -> dict[str, Any]:
    """A JSON-able copy of ``config`` (recorded beside the counts)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
