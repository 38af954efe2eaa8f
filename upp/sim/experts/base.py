"""The closed-loop pushing expert shared by the three skills.

A skill only says, each tick, how it wants the prompted block to move (:class:`PushIntent`: a
direction, an optional turn, a speed). The shared machine turns that into smooth EE poses the way
a careful operator would:

``approach``  pick a contact that suits the intent (a face whose inward normal is close to the
              direction, and a point on it), seeded-random among the sensible ones so that
              demonstrations are multimodal; then travel there around every block (the EE rides
              below their tops) along a visibility-graph path;
``push``      keep the pads flat on the face and push straight into it; the contact's offset
              from the face's middle is a lever arm that turns the block, either to steer it
              (its face square to the direction, so it travels along it) or by the turn the
              skill asks for;
``retreat``   back off and re-plan when the face no longer suits the intent, the contact was
              lost, the pads came close to another block, progress stalled or reversed, or
              (where the skill asks for it) the push shoves another block off the workspace.

When no contact suits the intent (a neighbour presses on the face, the workspace edge leaves no
room behind the block), the skill may offer an alternative, and otherwise the block is pushed a
few centimetres the most useful reachable way (towards the workspace centre near its edge).

All motion goes through :class:`~upp.sim.experts.motion.SmoothTracker` (bounded speed and
acceleration), and the action is the 7-D EE pose of docs/conventions.md (Frames) at a fixed height, yaw only.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from upp.sim.experts.config import ExpertConfig, Phase, PushIntent
from upp.sim.experts.contact import END_FACES, Contact, ee_pose_at, face_normal, push_angle
from upp.sim.experts.contact_planning import ContactPlan, ContactPlanning
from upp.sim.experts.guards import EdgeGuards
from upp.sim.experts.motion import MotionLimits, SmoothTracker
from upp.sim.experts.planner import Workspace
from upp.sim.experts.pusher import PusherFootprint
from upp.sim.experts.state import PlanarState
from upp.sim.geometry import angle_diff_mod_pi, unit, yaw_quat
from upp.sim.spec import TaskSpec


@dataclass
class ExpertStats:
    """Counters for diagnostics: how often the expert re-planned and why."""

    replans: dict[str, int] = field(default_factory=dict)
    plan_failures: int = 0

    def count(self, reason: str) -> None:
        self.replans[reason] = self.replans.get(reason, 0) + 1


class PushingExpert(EdgeGuards, ContactPlanning, ABC):
    """Closed-loop expert for one episode; ``reset`` then ``act`` once per 10 Hz tick."""

    task_name: str = ""
    guards_edges: bool = True
    """Whether pushes stop short of trapping the block at the workspace edge (see
    ``EdgeGuardConfig.edge_lookahead_m``); off for a skill whose goals may lie that close to the edge."""
    guards_shoving: bool = False
    """Whether a push that shoves another block off the workspace is broken off (see
    ``EdgeGuardConfig.shove_edge_m``); on for grouping, whose target must stay in reach.
    (Displacement and singulation do without it; singulation pushes through its cluster by design.)"""

    def __init__(
        self,
        config: ExpertConfig,
        footprint: PusherFootprint,
        workspace: Workspace,
        ee_height_m: float,
        dt_s: float,
        rng: np.random.Generator,
    ) -> None:
        self.cfg = config
        self.footprint = footprint
        self.workspace = workspace
        self.ee_height_m = float(ee_height_m)
        self.rng = rng
        self.limits = MotionLimits(
            config.max_speed_m_s,
            config.max_accel_m_s2,
            config.max_yaw_rate_rad_s,
            config.max_yaw_accel_rad_s2,
            dt_s,
        )
        self.tracker: SmoothTracker | None = None
        self.task: TaskSpec | None = None

    # ----------------------------------------------------------------- skill hooks
    @abstractmethod
    def intent(self, state: PlanarState) -> PushIntent:
        """How the prompted block should move now."""

    def may_touch_others(self) -> bool:
        """Whether the pads may touch other blocks at the contact (singulation in a cluster)."""
        return False

    def alternative_intent(self, state: PlanarState) -> PushIntent | None:
        """Another way to make progress when no contact suits :meth:`intent` (tried before the
        generic recovery); the skill may switch to it for the following ticks."""
        return None

    @abstractmethod
    def on_reset(self, state: PlanarState) -> None:
        """Per-episode choices of the skill (e.g. which side of the target to group on)."""

    # ----------------------------------------------------------------- episode
    def reset(self, state: PlanarState, task: TaskSpec) -> None:
        if task.task != self.task_name:
            raise ValueError(f"{type(self).__name__} handles {self.task_name!r} tasks, got {task.task!r}")
        task.check_objects(state.n_objects)
        self.task = task
        self.tracker = SmoothTracker(self.limits, state.ee_xy_m, state.ee_yaw_rad)
        self.nominal_yaw = state.ee_yaw_rad
        self.phase = Phase.APPROACH
        self.plan: ContactPlan | None = None
        self.retreat_target: np.ndarray | None = None
        self.avoid_faces: set[int] = set()
        self.recovery_from: np.ndarray | None = None
        self.recovery_dir: np.ndarray | None = None
        self.recover_next = False  # a push stalled or stopped at the edge: recover first
        self.stats = ExpertStats()
        self._best_progress = math.inf
        self._ticks_since_progress = 0
        self._push_start_xy = state.object_poses[:, :2].copy()  # (N, 2) when the push began
        self.on_reset(state)

    @property
    def source(self) -> int:
        assert self.task is not None, "call reset() first"
        return self.task.source_index

    @property
    def pushed(self) -> int:
        """The block the push machine pushes: the prompted one (a skill may push another for a
        while; the grouping expert brings its target the last centimetres, ``GroupingMode.FETCH``)."""
        return self.source

    def act(self, state: PlanarState) -> np.ndarray:
        """The next action (7,) [x, y, z, qw, qx, qy, qz] for ``state`` (observed before acting)."""
        if self.tracker is None:
            raise RuntimeError("call reset() before act()")
        intent = self._recovery_intent(state) or self.intent(state)
        target_xy, target_yaw, speed = self._target(state, intent)
        xy, yaw = self.tracker.step(target_xy, target_yaw, speed)
        xy = self.workspace.clip(xy)
        self.tracker.xy = xy
        return np.concatenate([xy, [self.ee_height_m], yaw_quat(yaw)])

    # ----------------------------------------------------------------- phases
    def _target(self, state: PlanarState, intent: PushIntent) -> tuple[np.ndarray, float, float]:
        handlers = {
            Phase.APPROACH: lambda: self._approach(state, intent),
            Phase.PUSH: lambda: self._push(state, intent),
            Phase.RETREAT: lambda: self._retreat(state),
        }
        for _ in range(3):  # a phase may hand over to another within the tick
            phase = self.phase
            out = handlers[phase]()
            if out is not None:
                return out
            if self.phase is phase:  # no handover: nothing feasible now (the state is the same)
                break
        # Nothing feasible this tick: hold still and try again next tick.
        assert self.tracker is not None
        return self.tracker.xy, self.tracker.yaw, self.cfg.max_speed_m_s

    def _start_retreat(self, state: PlanarState, reason: str) -> None:
        self.stats.count(reason)
        box = state.box(self.pushed)
        if self.plan is not None:
            away = face_normal(box, self.plan.contact.face)
            if reason == "stalled":
                self.avoid_faces = {self.plan.contact.face}
                # Stuck near the edge (the block against it, or the EE at it): recover first.
                band = self.cfg.edge_guard.edge_band_m
                self.recover_next = not self.workspace.shrunk(band).contains(box.center)
        else:
            away = (
                unit(state.ee_xy_m - box.center)
                if np.linalg.norm(state.ee_xy_m - box.center) > 1e-6
                else np.array([-1.0, 0.0])
            )
        self.retreat_target = self.workspace.clip(self.tracker.xy + away * self.cfg.retreat_m)
        self.plan = None
        self.phase = Phase.RETREAT

    def _retreat(self, state: PlanarState) -> tuple[np.ndarray, float, float] | None:
        assert self.tracker is not None and self.retreat_target is not None
        if np.linalg.norm(self.tracker.xy - self.retreat_target) < self.cfg.retreat_done_m:
            self.phase = Phase.APPROACH
            return None
        return self.retreat_target, self.tracker.yaw, self.cfg.engage_speed_m_s

    def _approach(self, state: PlanarState, intent: PushIntent) -> tuple[np.ndarray, float, float] | None:
        assert self.tracker is not None
        box = state.box(self.pushed)
        if self.plan is not None:
            moved = np.linalg.norm(box.center - self.plan.source_pose[:2])
            turned = abs(angle_diff_mod_pi(box.theta, self.plan.source_pose[2]))
            if moved > self.cfg.approach_moved_m or turned > self.cfg.approach_turned_rad:
                self.stats.count("moved_during_approach")
                self.plan = None
        if self.plan is None:
            if self.recover_next and self.recovery_from is None:
                self.recover_next = False
                self.plan = self._plan_recovery(state, intent)
            if self.plan is None:
                self.plan = self._plan_contact(state, intent)
            if self.plan is None and self.recovery_from is None:
                alternative = self.alternative_intent(state)
                if alternative is not None:
                    self.plan = self._plan_contact(state, alternative)
            if self.plan is None and self.recovery_from is None:
                # No face suits the push (the block is against the workspace edge or boxed in):
                # first push it a little towards the middle of the workspace.
                self.plan = self._plan_recovery(state, intent)
            if self.plan is None and self.guards_edges:
                # Nothing else moves the block: better a push towards the edge than none.
                self.plan = self._plan_contact(state, intent, guard_edges=False)
            if self.plan is None:
                self.stats.plan_failures += 1
                return None
        wps = self.plan.waypoints
        while len(wps) > 1 and np.linalg.norm(self.tracker.xy - wps[0]) < self.cfg.waypoint_switch_m:
            wps.pop(0)
        if len(wps) == 1 and np.linalg.norm(self.tracker.xy - wps[0]) < self.cfg.arrive_m:
            self.phase = Phase.PUSH
            self._push_start_xy = state.object_poses[:, :2].copy()
            self._best_progress = math.inf
            self._ticks_since_progress = 0
            return None
        return wps[0], self.plan.yaw_rad, self.cfg.max_speed_m_s

    def _push(self, state: PlanarState, intent: PushIntent) -> tuple[np.ndarray, float, float] | None:
        assert self.tracker is not None and self.plan is not None
        box = state.box(self.pushed)
        face = self.plan.contact.face
        limit = self.cfg.replan_end_angle_rad if face in END_FACES else self.cfg.replan_angle_rad
        if push_angle(box, face, intent.direction) > max(
            limit, self.plan.angle_rad + self.cfg.replan_slack_rad
        ):
            self._start_retreat(state, "face_turned")
            return None
        if intent.sides_only and self.plan.sides_only and face in END_FACES:
            # (a plan for the skill's alternative intent may push an end)
            self._start_retreat(state, "needs_side")
            return None
        if self.guards_shoving and self._shoving_off(state):
            self._start_retreat(state, "shoving_off")
            return None
        if self.plan.edge_guarded and self._traps(box, -face_normal(box, face)):
            self._start_retreat(state, "at_edge")
            self.recover_next = True
            return None
        lim = self._max_offset(box, face)
        offset = float(np.clip(self._offset_for(box, face, intent) + self.plan.offset_bias_m, -lim, lim))
        contact = Contact(face, offset)
        self.plan.contact = contact
        at_xy, contact_yaw = ee_pose_at(box, contact, self.footprint)
        if np.linalg.norm(state.ee_xy_m - at_xy) > self.cfg.contact_lost_m + self.cfg.standoff_m:
            self._start_retreat(state, "contact_lost")
            return None
        yaw = self._yaw_for(contact_yaw)
        if not self.may_touch_others():
            others = state.boxes(exclude=(self.pushed,))
            if (
                self.footprint.clearance(state.ee_xy_m, state.ee_yaw_rad, others)
                < self.cfg.near_other_share * self.cfg.pad_clearance_m
            ):
                self._start_retreat(state, "near_other_block")
                return None
        if intent.progress_m < self._best_progress - self.cfg.stall_progress_m:
            self._best_progress = intent.progress_m
            self._ticks_since_progress = 0
        else:
            self._ticks_since_progress += 1
            if self._ticks_since_progress > self.cfg.stall_ticks:
                self._start_retreat(state, "stalled")
                return None
            if intent.progress_m > self._best_progress + self.cfg.diverge_m:
                self._start_retreat(state, "diverging")  # e.g. the block slid past the goal
                return None
        # Run the target ahead of the contact, straight into the face (the block travels along the
        # face normal; the lever arm steers it); the tracker bounds the speed.
        target = at_xy - face_normal(box, face) * self.cfg.push_lead_m
        in_contact = np.linalg.norm(state.ee_xy_m - at_xy) < self.cfg.in_contact_m
        speed = intent.speed_m_s if in_contact else min(intent.speed_m_s, self.cfg.engage_speed_m_s)
        return target, yaw, speed
