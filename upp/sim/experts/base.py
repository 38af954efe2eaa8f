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
from upp.sim.experts.contact import (
    END_FACES,
    Contact,
    closest_equivalent_yaw,
    contact_half_width,
    ee_pose_at,
    face_normal,
    max_offset,
    push_angle,
)
from upp.sim.experts.geometry import Box, angle_diff_mod_pi, cross2, unit
from upp.sim.experts.motion import MotionLimits, SmoothTracker
from upp.sim.experts.planner import NoPathError, Workspace, plan_path
from upp.sim.experts.pusher import PusherFootprint
from upp.sim.experts.state import PlanarState
from upp.sim.geometry import yaw_quat
from upp.sim.spec import TaskSpec

EDGE_BAND_M = 0.06
"""A block whose centre is this close to the workspace edge is recovered towards the centre."""
EDGE_LOOKAHEAD_M = 0.01
RECOVERY_COS = 0.3
"""A push that drives a block in the edge band outwards stops while, ``EDGE_LOOKAHEAD_M`` further
on, the EE could still reach a face that pushes the block back towards the centre (a component
above ``RECOVERY_COS``): past that point no contact can bring it back."""
SHOVE_M = 0.01
SHOVE_EDGE_M = 0.04
"""A push that has moved another block ``SHOVE_M`` since it began and brought it within
``SHOVE_EDGE_M`` of the workspace edge (or past it), nearer to it than it was, is broken off and
re-planned: pushed on, the prompted block shoved the target off the reachable table, and the
episode was lost (grouping scene 70 of 200)."""


@dataclass
class _Plan:
    contact: Contact
    waypoints: list[np.ndarray]
    yaw_rad: float
    source_pose: np.ndarray  # (3,) block pose when planned
    angle_rad: float  # push angle when planned
    offset_bias_m: float = 0.0  # kept shift of the contact from the intent's offset
    sides_only: bool = False  # planned for an intent that asked for a long side
    edge_guarded: bool = True  # stops short of trapping the block at the edge (see _traps)


@dataclass
class ExpertStats:
    """Counters for diagnostics: how often the expert re-planned and why."""

    replans: dict[str, int] = field(default_factory=dict)
    plan_failures: int = 0

    def count(self, reason: str) -> None:
        self.replans[reason] = self.replans.get(reason, 0) + 1


class PushingExpert(ABC):
    """Closed-loop expert for one episode; ``reset`` then ``act`` once per 10 Hz tick."""

    task_name: str = ""
    guards_edges: bool = True
    """Whether pushes stop short of trapping the block at the workspace edge (see
    ``EDGE_LOOKAHEAD_M``); off for a skill whose goals may lie that close to the edge."""
    guards_shoving: bool = False
    """Whether a push that shoves another block off the workspace is broken off (see
    ``SHOVE_M``); on for grouping, whose target must stay in reach. (Displacement and
    singulation were measured without it; singulation pushes through its cluster by design.)"""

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
        self.plan: _Plan | None = None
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
            out = handlers[self.phase]()
            if out is not None:
                return out
        # Nothing feasible this tick: hold still and try again next tick.
        assert self.tracker is not None
        return self.tracker.xy, self.tracker.yaw, self.cfg.max_speed_m_s

    def _recovery_intent(self, state: PlanarState) -> PushIntent | None:
        """While recovering: push the block ``recovery_push_m`` straight into the face chosen by
        :meth:`_plan_recovery`."""
        if self.recovery_from is None:
            return None
        p = state.object_poses[self.source, :2]
        moved = float(np.linalg.norm(p - self.recovery_from))
        if moved > self.cfg.recovery_push_m or self.recovery_dir is None:
            self.recovery_from = None
            if self.phase == Phase.PUSH:
                self._start_retreat(state, "recovered")
            return None
        return PushIntent(self.recovery_dir, self.cfg.engage_speed_m_s, self.cfg.recovery_push_m - moved)

    def _inward(self, box: Box) -> np.ndarray | None:
        """Unit direction (2,) away from the workspace edges within ``EDGE_BAND_M`` of the block's
        centre (along an edge's normal, or between two at a corner); None away from the edges."""
        ws, c = self.workspace, box.center
        n = np.array(
            [
                float(c[0] - ws.x_min < EDGE_BAND_M) - float(ws.x_max - c[0] < EDGE_BAND_M),
                float(c[1] - ws.y_min < EDGE_BAND_M) - float(ws.y_max - c[1] < EDGE_BAND_M),
            ]
        )
        return unit(n) if np.any(n) else None

    def _recoverable(self, box: Box) -> bool:
        """Whether the EE can reach some face of ``box`` that pushes it away from the near edges."""
        inward = self._inward(box)
        if inward is None:
            return True
        for face in range(4):
            if float(-face_normal(box, face) @ inward) < RECOVERY_COS:
                continue
            lim = max_offset(box, face, self.footprint)
            if any(self._pre_contact(box, Contact(face, s)) is not None for s in (0.0, -lim, lim)):
                return True
        return False

    def _traps(self, box: Box, push: np.ndarray) -> bool:
        """Whether pushing ``box`` (in the edge band) a little further along the unit ``push``
        leaves the EE no face to push it back from (see ``EDGE_LOOKAHEAD_M``)."""
        inward = self._inward(box) if self.guards_edges else None
        if inward is None or float(push @ inward) >= 0.0:
            return False
        ahead = box.center + push * EDGE_LOOKAHEAD_M
        return not self._recoverable(box.moved(ahead[0], ahead[1], box.theta))

    def _shoving_off(self, state: PlanarState) -> bool:
        """Whether the push under way is shoving another block off the workspace: moved by
        ``SHOVE_M``, now within ``SHOVE_EDGE_M`` of an edge (or past it) and nearer to it than
        when the push began (see ``SHOVE_M``)."""
        ws = self.workspace

        def edge_m(xy: np.ndarray) -> float:  # distance inside the nearest edge (< 0: past it)
            return float(min(xy[0] - ws.x_min, ws.x_max - xy[0], xy[1] - ws.y_min, ws.y_max - xy[1]))

        for i in range(state.n_objects):
            xy, start = state.object_poses[i, :2], self._push_start_xy[i]
            if i == self.source or float(np.linalg.norm(xy - start)) <= SHOVE_M:
                continue
            if edge_m(xy) < SHOVE_EDGE_M and edge_m(xy) < edge_m(start) - 0.5 * SHOVE_M:
                return True
        return False

    def _pre_contact(self, box: Box, contact: Contact) -> tuple[np.ndarray, float] | None:
        """EE pose before moving onto ``contact``: ``standoff_m`` back from the face, or closer
        where the workspace edge leaves less room; None when even the contact is out of reach."""
        if not self.workspace.contains(ee_pose_at(box, contact, self.footprint)[0]):
            return None
        for standoff in (self.cfg.standoff_m, 0.6 * self.cfg.standoff_m, 0.3 * self.cfg.standoff_m):
            pre_xy, yaw = ee_pose_at(box, contact, self.footprint, standoff)
            if self.workspace.contains(pre_xy):
                return pre_xy, yaw
        return None

    def _plan_recovery(self, state: PlanarState, intent: PushIntent) -> _Plan | None:
        """No contact suits the intent (the block is against the workspace edge, or the face
        behind it is pressed against a neighbour): push it a little, straight into whichever
        reachable face moves it most along the intent (towards the workspace centre when it is
        near the edge), then try again."""
        box = state.box(self.source)
        inward = self.workspace.center - box.center
        inward = unit(inward) if np.linalg.norm(inward) > 1e-3 else intent.direction
        near_edge = not self.workspace.shrunk(EDGE_BAND_M).contains(box.center)
        preferred = inward if near_edge else intent.direction
        region = self.workspace.shrunk(0.02)
        others = state.boxes(exclude=(self.source,))
        cands: list[tuple[float, Contact]] = []
        for face in range(4):
            push = -face_normal(box, face)
            after = box.center + push * self.cfg.recovery_push_m
            outward = near_edge and float(push @ inward) < -0.2
            if outward or not (region.contains(after) or float(push @ inward) > 0.3):
                continue
            lim = max_offset(box, face, self.footprint)
            for offset in (0.0, -0.5 * lim, 0.5 * lim, -lim, lim):  # the middle first
                contact = Contact(face, offset)
                touches = self._touches_others(box, contact, others)
                if touches is None or touches:
                    continue
                cands.append(
                    (math.exp(4.0 * float(push @ preferred)) * (1.0 - 0.1 * abs(offset) / lim), contact)
                )
        self.stats.count("recovery")
        self.recovery_from = box.center
        while cands:
            best = max(range(len(cands)), key=lambda k: cands[k][0])
            contact = cands.pop(best)[1]
            self.recovery_dir = -face_normal(box, contact.face)
            plan = self._plan_among(state, self._recovery_intent(state), [(1.0, contact)], keep_offset=True)
            if plan is not None:
                return plan
        self.recovery_dir = None
        return None

    def _start_retreat(self, state: PlanarState, reason: str) -> None:
        self.stats.count(reason)
        box = state.box(self.source)
        if self.plan is not None:
            away = face_normal(box, self.plan.contact.face)
            if reason == "stalled":
                self.avoid_faces = {self.plan.contact.face}
                # Stuck near the edge (the block against it, or the EE at it): recover first.
                self.recover_next = not self.workspace.shrunk(EDGE_BAND_M).contains(box.center)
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
        if np.linalg.norm(self.tracker.xy - self.retreat_target) < 0.005:
            self.phase = Phase.APPROACH
            return None
        return self.retreat_target, self.tracker.yaw, self.cfg.engage_speed_m_s

    def _approach(self, state: PlanarState, intent: PushIntent) -> tuple[np.ndarray, float, float] | None:
        assert self.tracker is not None
        box = state.box(self.source)
        if self.plan is not None:
            moved = np.linalg.norm(box.center - self.plan.source_pose[:2])
            turned = abs(angle_diff_mod_pi(box.theta, self.plan.source_pose[2]))
            if moved > 0.01 or turned > 0.1:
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
        if len(wps) == 1 and np.linalg.norm(self.tracker.xy - wps[0]) < 0.008:
            self.phase = Phase.PUSH
            self._push_start_xy = state.object_poses[:, :2].copy()
            self._best_progress = math.inf
            self._ticks_since_progress = 0
            return None
        return wps[0], self.plan.yaw_rad, self.cfg.max_speed_m_s

    def _offset_for(self, box: Box, face: int, intent: PushIntent) -> float:
        """Contact offset along the face: a lever arm that turns the block the way the intent wants.

        The pads push along the face's inward normal; a contact ``s`` from the face's midpoint
        gives a torque of sign ``s`` (counter-clockwise for s > 0). With a free orientation the
        block is steered so that its face turns square to the intended direction (then the block
        travels along it); otherwise it is turned by the intent's ``rotation_rad``.
        """
        if intent.rotation_rad is None:
            push = -face_normal(box, face)
            turn = math.atan2(cross2(push, intent.direction), float(push @ intent.direction))
        else:
            turn = intent.rotation_rad
        # A flat contact turns the block only once the push line leaves the contact patch: offset
        # by a share of the patch's half width first (ramped in over ``lever_ramp_rad``).
        patch = self.cfg.lever_deadband * contact_half_width(face, self.footprint)
        ramp = min(abs(turn) / self.cfg.lever_ramp_rad, 1.0)
        lever = math.copysign(patch * ramp, turn) + self.cfg.rotation_gain_m_per_rad * turn
        lim = min(max_offset(box, face, self.footprint), self.cfg.max_rotation_offset_m)
        return float(np.clip(lever, -lim, lim))

    def _yaw_for(self, contact_yaw: float) -> float:
        yaw = closest_equivalent_yaw(contact_yaw, self.tracker.yaw if self.tracker else self.nominal_yaw)
        if abs(yaw - self.nominal_yaw) > self.cfg.yaw_range_rad:
            yaw = closest_equivalent_yaw(contact_yaw, self.nominal_yaw)
        return yaw

    def _candidate_contacts(
        self,
        state: PlanarState,
        intent: PushIntent,
        side_max_rad: float,
        end_max_rad: float,
        spread: bool = False,
        guard_edges: bool = True,
    ) -> list[tuple[float, Contact]]:
        """Reachable contacts whose push angle is within the limits, with sampling weights: around
        the offset the intent asks for, or (``spread``) anywhere along the face, for when that
        part of the face is pressed against a neighbour or out of reach."""
        box = state.box(self.source)
        others = state.boxes(exclude=(self.source,))
        cands: list[tuple[float, Contact]] = []
        for face in range(4):
            angle = push_angle(box, face, intent.direction)
            is_end = face in END_FACES
            if (is_end and intent.sides_only) or angle > (end_max_rad if is_end else side_max_rad):
                continue
            if guard_edges and self._traps(box, -face_normal(box, face)):
                continue
            weight = math.cos(angle) ** 2 * (self.cfg.end_face_weight if is_end else 1.0) + 1e-3
            if face in self.avoid_faces:
                weight *= 0.2
            base = self._offset_for(box, face, intent)
            lim = max_offset(box, face, self.footprint)
            if spread:
                offsets = np.linspace(-lim, lim, 5)
            else:
                offsets = np.clip(base + self.rng.normal(0.0, self.cfg.contact_jitter_m, 3), -lim, lim)
            for s in offsets.tolist():
                contact = Contact(face, s)
                touches = self._touches_others(box, contact, others)
                if touches is None:
                    continue
                if touches and not self.may_touch_others():
                    continue
                cands.append((weight * (0.05 if touches else 1.0), contact))
        return cands

    def _touches_others(self, box: Box, contact: Contact, others: list[Box]) -> bool | None:
        """Whether the pads come closer than ``pad_clearance_m`` to another block at the
        pre-contact or the contact pose; None when the contact has no pre-contact pose."""
        pre = self._pre_contact(box, contact)
        if pre is None:
            return None
        pre_xy, yaw = pre
        at_xy, _ = ee_pose_at(box, contact, self.footprint)
        limit = self.cfg.pad_clearance_m
        return bool(
            self.footprint.clearance(pre_xy, yaw, others) < limit
            or self.footprint.clearance(at_xy, yaw, others) < limit
        )

    def _plan_contact(self, state: PlanarState, intent: PushIntent, guard_edges: bool = True) -> _Plan | None:
        """Choose a contact (seeded, weighted) and a collision-free path to its pre-contact pose;
        with ``guard_edges`` none that would trap the block at the workspace edge."""
        tiers = (
            (self.cfg.side_max_angle_rad, self.cfg.end_max_angle_rad),
            (self.cfg.fallback_side_max_angle_rad, self.cfg.fallback_end_max_angle_rad),
        )
        plan = None
        for side_max, end_max in tiers:
            cands = self._candidate_contacts(state, intent, side_max, end_max, guard_edges=guard_edges)
            plan = self._plan_among(state, intent, cands)
            if plan is not None:
                break
        if plan is None:
            side_max, end_max = tiers[-1]
            spread = self._candidate_contacts(state, intent, side_max, end_max, True, guard_edges)
            plan = self._plan_among(state, intent, spread, keep_offset=True)
        if plan is not None:
            plan.edge_guarded = guard_edges
        return plan

    def _plan_among(
        self,
        state: PlanarState,
        intent: PushIntent,
        cands: list[tuple[float, Contact]],
        keep_offset: bool = False,
    ) -> _Plan | None:
        """Sample a contact by weight and plan the way there; ``keep_offset`` keeps the contact's
        shift from the intent's offset while pushing (a spot chosen because it is reachable)."""
        assert self.tracker is not None
        box = state.box(self.source)
        all_boxes = state.boxes()
        while cands:
            w = np.array([c[0] for c in cands])
            k = int(self.rng.choice(len(cands), p=w / w.sum()))
            _, contact = cands.pop(k)
            pre = self._pre_contact(box, contact)
            if pre is None:
                continue
            pre_xy, contact_yaw = pre
            path = self._transit_path(pre_xy, all_boxes)
            if path is None:
                continue
            self.avoid_faces = set()
            angle = push_angle(box, contact.face, intent.direction)
            bias = contact.offset_m - self._offset_for(box, contact.face, intent) if keep_offset else 0.0
            return _Plan(
                contact,
                list(path),
                self._yaw_for(contact_yaw),
                np.array([box.x, box.y, box.theta]),
                angle,
                bias,
                intent.sides_only,
            )
        return None

    def _transit_path(self, goal_xy: np.ndarray, boxes: list[Box]) -> np.ndarray | None:
        """A path to ``goal_xy`` around every block: with a comfortable margin if possible, else
        just clear of the footprint's circle (safe at any yaw), else closer where the goal is cramped."""
        assert self.tracker is not None
        goal_clear = float(min(b.signed_distance(goal_xy) for b in boxes)) - 1e-3
        r = self.footprint.radius_m
        options = {min(r + self.cfg.transit_margin_m, goal_clear), min(r + 1e-3, goal_clear)}
        for clearance in sorted(options, reverse=True):
            if clearance < self.cfg.min_transit_clearance_m:
                continue
            try:
                return plan_path(
                    self.tracker.xy, goal_xy, boxes, clearance, self.workspace, self.rng, self.cfg.path_jitter
                )
            except NoPathError:
                continue
        return None

    def _push(self, state: PlanarState, intent: PushIntent) -> tuple[np.ndarray, float, float] | None:
        assert self.tracker is not None and self.plan is not None
        box = state.box(self.source)
        face = self.plan.contact.face
        limit = self.cfg.replan_end_angle_rad if face in END_FACES else self.cfg.replan_angle_rad
        if push_angle(box, face, intent.direction) > max(limit, self.plan.angle_rad + 0.17):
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
        lim = max_offset(box, face, self.footprint)
        offset = float(np.clip(self._offset_for(box, face, intent) + self.plan.offset_bias_m, -lim, lim))
        contact = Contact(face, offset)
        self.plan.contact = contact
        at_xy, contact_yaw = ee_pose_at(box, contact, self.footprint)
        if np.linalg.norm(state.ee_xy_m - at_xy) > self.cfg.contact_lost_m + self.cfg.standoff_m:
            self._start_retreat(state, "contact_lost")
            return None
        yaw = self._yaw_for(contact_yaw)
        if not self.may_touch_others():
            others = state.boxes(exclude=(self.source,))
            if (
                self.footprint.clearance(state.ee_xy_m, state.ee_yaw_rad, others)
                < 0.5 * self.cfg.pad_clearance_m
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
        in_contact = np.linalg.norm(state.ee_xy_m - at_xy) < 0.006
        speed = intent.speed_m_s if in_contact else min(intent.speed_m_s, self.cfg.engage_speed_m_s)
        return target, yaw, speed
