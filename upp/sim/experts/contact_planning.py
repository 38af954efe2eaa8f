"""Contact planning of the push machine (a mixin of :class:`~upp.sim.experts.base.PushingExpert`):
which face and point suit the skill's intent, the pre-contact pose, and the transit path there
around every block.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upp.sim.experts.config import PushIntent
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
from upp.sim.experts.planner import NoPathError, plan_path
from upp.sim.experts.state import PlanarState
from upp.sim.geometry import Box, cross2


@dataclass
class ContactPlan:
    """A chosen contact, the path to its pre-contact pose, and what it was planned for."""

    contact: Contact
    waypoints: list[np.ndarray]
    yaw_rad: float
    source_pose: np.ndarray  # (3,) block pose when planned
    angle_rad: float  # push angle when planned
    offset_bias_m: float = 0.0  # kept shift of the contact from the intent's offset
    sides_only: bool = False  # planned for an intent that asked for a long side
    edge_guarded: bool = True  # stops short of trapping the block at the edge (see _traps)


class ContactPlanning:
    """Candidate contacts, their choice among the sensible ones (seeded), and transit paths."""

    def _max_offset(self, box: Box, face: int) -> float:
        """:func:`~upp.sim.experts.contact.max_offset` with the configured margins."""
        c = self.cfg.contact
        return max_offset(box, face, self.footprint, c.face_end_margin_m, c.min_offset_range_m)

    def _pre_contact(self, box: Box, contact: Contact) -> tuple[np.ndarray, float] | None:
        """EE pose before moving onto ``contact``: ``standoff_m`` back from the face, or closer
        where the workspace edge leaves less room; None when even the contact is out of reach."""
        if not self.workspace.contains(ee_pose_at(box, contact, self.footprint)[0]):
            return None
        c = self.cfg.contact
        for standoff in (
            self.cfg.standoff_m,
            c.near_standoff_share * self.cfg.standoff_m,
            c.close_standoff_share * self.cfg.standoff_m,
        ):
            pre_xy, yaw = ee_pose_at(box, contact, self.footprint, standoff)
            if self.workspace.contains(pre_xy):
                return pre_xy, yaw
        return None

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
        lim = min(self._max_offset(box, face), self.cfg.max_rotation_offset_m)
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
        c = self.cfg.contact
        box = state.box(self.pushed)
        others = state.boxes(exclude=(self.pushed,))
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
                weight *= c.avoid_face_weight
            base = self._offset_for(box, face, intent)
            lim = self._max_offset(box, face)
            if spread:
                offsets = np.linspace(-lim, lim, c.spread_samples)
            else:
                jitter = self.rng.normal(0.0, self.cfg.contact_jitter_m, c.jitter_samples)
                offsets = np.clip(base + jitter, -lim, lim)
            for s in offsets.tolist():
                contact = Contact(face, s)
                touches = self._touches_others(box, contact, others)
                if touches is None:
                    continue
                if touches and not self.may_touch_others():
                    continue
                cands.append((weight * (c.touch_weight if touches else 1.0), contact))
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

    def _plan_contact(
        self, state: PlanarState, intent: PushIntent, guard_edges: bool = True
    ) -> ContactPlan | None:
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
    ) -> ContactPlan | None:
        """Sample a contact by weight and plan the way there; ``keep_offset`` keeps the contact's
        shift from the intent's offset while pushing (a spot chosen because it is reachable)."""
        assert self.tracker is not None
        box = state.box(self.pushed)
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
            return ContactPlan(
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
        tight = r + self.cfg.contact.tight_transit_margin_m
        options = {min(r + self.cfg.transit_margin_m, goal_clear), min(tight, goal_clear)}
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
