"""The safety layer: always between a policy and a robot backend.

Each control tick goes through :meth:`SafetyLayer.tick`:

1. **watchdog**: the observation's parts (images, joint states, object poses where the policy reads
   them) must be younger than their bounds; otherwise the arm holds, the policy is not consulted
   (its observation window gets no stale frame), and after ``max_hold_s`` of stale data the layer
   gives up with a :class:`~upp.robot.protocol.RobotError` naming what is missing;
2. **pose limits**: the policy's pose passes :class:`upp.runtime.guard.MotionGuard` (NaN/inf
   rejection, workspace box, z floor and ceiling, EE step and yaw step per tick, tool-down projection);
3. **joint limits**: the backend's IK solves the guarded pose from the measured joints; an IK
   failure, a non-finite solution or a joint step above ``max_joint_step_rad`` (an IK branch flip,
   never a normal 10 Hz motion) holds the arm instead;
4. **dry run**: the joint targets are logged and counted, not sent.

Every intervention is logged (``logging`` warning with the tick) and counted; :meth:`SafetyLayer.report`
gives the motion guard's counts and the layer's own (:data:`EVENTS`). A hold re-sends the last
command (the arm settles where it was told to go; see the backend's ``hold``), once per stale spell.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from upp.robot.protocol import STREAMS, Observation, RobotBackend, RobotError
from upp.runtime.guard import EVENTS as GUARD_EVENTS
from upp.runtime.guard import GuardConfig, MotionGuard
from upp.validate import check_positive

log = logging.getLogger(__name__)

EVENTS: tuple[str, ...] = (
    *(f"stale_{s}" for s in STREAMS),
    "ik_failed",
    "rejected_joint_step",
    "held",
    "dry_run",
)
"""What the safety layer counts beside the motion guard's :data:`upp.runtime.guard.EVENTS`."""

ARM_JOINTS = 6
"""joint1..joint6 lead the joint vector; the gripper follows and is not step-limited."""


@dataclass(frozen=True)
class SafetyConfig:
    """Limits of the safety layer (Hydra ``deploy.yaml``, key ``safety``).

    Args:
        max_joint_step_rad: largest arm-joint change from the measured joints in one tick: above
            the motion guard's yaw step (0.5 rad per tick, which joint 6 follows one to one) and
            what a 5 cm EE step needs, far below an IK branch flip (the authors' IK refused steps
            above pi/10 at a higher command rate).
        max_image_age_s, max_joint_age_s, max_object_age_s: watchdog bounds (cameras run at
            15 fps, joint states at tens of Hz: a few periods).
        max_hold_s: stale data for longer than this ends the session (RobotError).
        dry_run: log the joint targets, send nothing.
    """

    max_joint_step_rad: float = 0.6
    max_image_age_s: float = 0.5
    max_joint_age_s: float = 0.25
    max_object_age_s: float = 0.5
    max_hold_s: float = 10.0
    dry_run: bool = False

    def __post_init__(self) -> None:
        check_positive(
            self, "max_joint_step_rad", "max_image_age_s", "max_joint_age_s", "max_object_age_s", "max_hold_s"
        )
        if not isinstance(self.dry_run, bool):
            raise ValueError(f"SafetyConfig.dry_run must be true or false, got {self.dry_run!r}")

    def bound(self, stream: str) -> float:
        """The watchdog's age bound of ``stream`` (one of :data:`~upp.robot.protocol.STREAMS`)."""
        return {
            "table": self.max_image_age_s,
            "wrist": self.max_image_age_s,
            "joints": self.max_joint_age_s,
            "objects": self.max_object_age_s,
        }[stream]


@dataclass
class TickResult:
    """What one tick did: ``sent`` (joint targets went to the robot), the guarded ``pose`` (None on
    a stale tick), the ``joints`` solved for it, this tick's ``events`` and its ``observation``."""

    sent: bool
    observation: Observation
    pose: np.ndarray | None = None
    joints: np.ndarray | None = None
    events: list[str] = field(default_factory=list)

    @property
    def held(self) -> bool:
        return not self.sent


class SafetyLayer:
    """The checks of the module docstring around one backend.

    Args:
        backend: the robot.
        guard: pose limits (``conf/guard``).
        config: the layer's own limits.
        streams: the observation parts the watchdog checks (default: both cameras and the joints;
            add ``objects`` for a policy that reads object poses).
        clock: the monotonic clock observation stamps use.
    """

    def __init__(
        self,
        backend: RobotBackend,
        guard: GuardConfig | None = None,
        config: SafetyConfig | None = None,
        streams: Sequence[str] = ("table", "wrist", "joints"),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        unknown = sorted(set(streams) - set(STREAMS))
        if unknown:
            raise ValueError(f"watchdog streams {unknown} are not among {list(STREAMS)}")
        self.backend = backend
        self.config = config if config is not None else SafetyConfig()
        self.guard = MotionGuard(guard)
        self.streams = tuple(streams)
        self.clock = clock
        self.counts: Counter[str] = Counter()
        self.ticks = 0
        self._stale_since: float | None = None

    # ------------------------------------------------------------------------------ reporting
    def report(self) -> dict[str, int]:
        """Ticks, the motion guard's counts (``guard/<event>``) and the layer's (:data:`EVENTS`)."""
        guard = self.guard.report()
        return {
            "ticks": self.ticks,
            **{f"guard/{e}": guard[e] for e in GUARD_EVENTS},
            **{e: self.counts[e] for e in EVENTS},
        }

    def interventions(self) -> int:
        """How many times anything was changed or withheld (every count but ticks and dry runs)."""
        return sum(v for k, v in self.report().items() if k not in ("ticks", "dry_run"))

    def _event(self, events: list[str], name: str, detail: str) -> None:
        self.counts[name] += 1
        events.append(name)
        log.warning("safety: tick %d: %s (%s)", self.ticks, name, detail)

    # ------------------------------------------------------------------------------ the tick
    def tick(self, act: Callable[[Observation], np.ndarray]) -> TickResult:
        """One control tick: observe, check, ask ``act`` for a pose (fresh data only), guard, send."""
        self.ticks += 1
        obs = self.backend.observe()
        now = self.clock()
        events: list[str] = []
        ages = obs.ages(now)
        stale = [s for s in self.streams if not ages[s] <= self.config.bound(s)]
        if stale:
            for s in stale:
                self._event(events, f"stale_{s}", f"{ages[s]:.3f} s old, bound {self.config.bound(s)} s")
            if self._stale_since is None:
                self._stale_since = now
                self._hold(events, "stale data")
            elif now - self._stale_since > self.config.max_hold_s:
                worst = ", ".join(f"{s} {ages[s]:.1f} s old" for s in stale)
                raise RobotError(
                    f"no fresh robot data for {now - self._stale_since:.1f} s (max_hold_s="
                    f"{self.config.max_hold_s}): {worst}; the arm holds its last command"
                )
            return TickResult(False, obs, events=events)
        self._stale_since = None
        action = np.asarray(act(obs), dtype=np.float64)
        return self._command(action, obs, events)

    def _command(self, action: np.ndarray, obs: Observation, events: list[str]) -> TickResult:
        before = Counter(self.guard.counts)
        pose = self.guard(action, obs.ee_pose)
        for e in GUARD_EVENTS:
            if self.guard.counts[e] > before[e]:
                events.append(f"guard/{e}")
                log.warning(
                    "safety: tick %d: guard %s (asked %s, commanding %s)", self.ticks, e, action, pose
                )
        joints = self.backend.solve(pose, obs.joints)
        if joints is None or not np.isfinite(joints).all():
            self._event(events, "ik_failed", f"no joint solution for {np.round(pose, 4).tolist()}")
            self._hold(events, "IK failed")
            return TickResult(False, obs, pose, None, events)
        step = float(np.max(np.abs(joints[:ARM_JOINTS] - obs.joints[:ARM_JOINTS])))
        if step > self.config.max_joint_step_rad:
            self._event(
                events,
                "rejected_joint_step",
                f"{step:.3f} rad > {self.config.max_joint_step_rad:.3f} rad to {np.round(joints, 3).tolist()}",
            )
            self._hold(events, "joint step")
            return TickResult(False, obs, pose, joints, events)
        if self.config.dry_run:
            self.guard.rebase()  # nothing moves: each dry-run command is a step from the real arm
            self.counts["dry_run"] += 1
            events.append("dry_run")
            log.info(
                "safety: tick %d: dry run, not sent: joints %s", self.ticks, np.round(joints, 4).tolist()
            )
            return TickResult(False, obs, pose, joints, events)
        self.backend.command_joints(joints)
        return TickResult(True, obs, pose, joints, events)

    def _hold(self, events: list[str], why: str) -> None:
        self._event(events, "held", why)
        self.guard.rebase()  # the arm stays: the next step is measured from where it is
        if not self.config.dry_run:
            self.backend.hold()

    # ------------------------------------------------------------------------------ the end
    def stop(self, why: str) -> dict[str, Any]:
        """Hold and stop the backend (also in dry run: a hold sends nothing new); returns the report."""
        log.warning("safety: stopping after %d ticks: %s", self.ticks, why)
        self.counts["held"] += 1
        if not self.config.dry_run:
            self.backend.stop()
        return self.report()
