"""The push machine's guards and recoveries (a mixin of :class:`~upp.sim.experts.base.PushingExpert`).

A block near the workspace edge is pushed back towards the centre before the skill goes on; a
push that would trap the block at the edge (no face left that brings it back) stops short; where a
skill asks for it, a push that shoves another block off the workspace is broken off.
"""

from __future__ import annotations

import math

import numpy as np

from upp.sim.experts.config import Phase, PushIntent
from upp.sim.experts.contact import Contact, face_normal
from upp.sim.experts.contact_planning import ContactPlan
from upp.sim.experts.state import PlanarState
from upp.sim.geometry import Box, unit


class EdgeGuards:
    """Guards and recovery pushes; reads the machine's state (``self.cfg``, ``self.workspace``,
    ``self.phase``, ...) and plans through :class:`~upp.sim.experts.contact_planning.ContactPlanning`.
    Their tuned numbers are ``self.cfg.edge_guard`` (:class:`~upp.sim.experts.config.EdgeGuardConfig`)."""

    def _recovery_intent(self, state: PlanarState) -> PushIntent | None:
        """While recovering: push the block ``recovery_push_m`` straight into the face chosen by
        :meth:`_plan_recovery`."""
        if self.recovery_from is None:
            return None
        p = state.object_poses[self.pushed, :2]
        moved = float(np.linalg.norm(p - self.recovery_from))
        if moved > self.cfg.recovery_push_m or self.recovery_dir is None:
            self.recovery_from = None
            if self.phase == Phase.PUSH:
                self._start_retreat(state, "recovered")
            return None
        return PushIntent(self.recovery_dir, self.cfg.engage_speed_m_s, self.cfg.recovery_push_m - moved)

    def _inward(self, box: Box) -> np.ndarray | None:
        """Unit direction (2,) away from the workspace edges within ``edge_band_m`` of the block's
        centre (along an edge's normal, or between two at a corner); None away from the edges."""
        ws, c, band = self.workspace, box.center, self.cfg.edge_guard.edge_band_m
        n = np.array(
            [
                float(c[0] - ws.x_min < band) - float(ws.x_max - c[0] < band),
                float(c[1] - ws.y_min < band) - float(ws.y_max - c[1] < band),
            ]
        )
        return unit(n) if np.any(n) else None

    def _recoverable(self, box: Box) -> bool:
        """Whether the EE can reach some face of ``box`` that pushes it away from the near edges."""
        inward = self._inward(box)
        if inward is None:
            return True
        for face in range(4):
            if float(-face_normal(box, face) @ inward) < self.cfg.edge_guard.recovery_cos:
                continue
            lim = self._max_offset(box, face)
            if any(self._pre_contact(box, Contact(face, s)) is not None for s in (0.0, -lim, lim)):
                return True
        return False

    def _traps(self, box: Box, push: np.ndarray) -> bool:
        """Whether pushing ``box`` (in the edge band) a little further along the unit ``push``
        leaves the EE no face to push it back from (see ``EdgeGuardConfig.edge_lookahead_m``)."""
        inward = self._inward(box) if self.guards_edges else None
        if inward is None or float(push @ inward) >= 0.0:
            return False
        ahead = box.center + push * self.cfg.edge_guard.edge_lookahead_m
        return not self._recoverable(box.moved(ahead[0], ahead[1], box.theta))

    def _shoving_off(self, state: PlanarState) -> bool:
        """Whether the push under way is shoving another block off the workspace: moved by
        ``shove_m``, now within ``shove_edge_m`` of an edge (or past it) and nearer to it (by half
        ``shove_m``) than when the push began (see ``EdgeGuardConfig.shove_edge_m``)."""
        ws, g = self.workspace, self.cfg.edge_guard

        def edge_m(xy: np.ndarray) -> float:  # distance inside the nearest edge (< 0: past it)
            return float(min(xy[0] - ws.x_min, ws.x_max - xy[0], xy[1] - ws.y_min, ws.y_max - xy[1]))

        for i in range(state.n_objects):
            xy, start = state.object_poses[i, :2], self._push_start_xy[i]
            if i == self.pushed or float(np.linalg.norm(xy - start)) <= g.shove_m:
                continue
            if edge_m(xy) < g.shove_edge_m and edge_m(xy) < edge_m(start) - 0.5 * g.shove_m:
                return True
        return False

    def _plan_recovery(self, state: PlanarState, intent: PushIntent) -> ContactPlan | None:
        """No contact suits the intent (the block is against the workspace edge, or the face
        behind it is pressed against a neighbour): push it a little, straight into whichever
        reachable face moves it most along the intent (towards the workspace centre when it is
        near the edge), then try again."""
        g = self.cfg.edge_guard
        box = state.box(self.pushed)
        inward = self.workspace.center - box.center
        inward = unit(inward) if np.linalg.norm(inward) > 1e-3 else intent.direction
        near_edge = not self.workspace.shrunk(g.edge_band_m).contains(box.center)
        preferred = inward if near_edge else intent.direction
        region = self.workspace.shrunk(g.recovery_inset_m)
        others = state.boxes(exclude=(self.pushed,))
        cands: list[tuple[float, Contact]] = []
        for face in range(4):
            push = -face_normal(box, face)
            after = box.center + push * self.cfg.recovery_push_m
            outward = near_edge and float(push @ inward) < -g.recovery_outward_cos
            if outward or not (region.contains(after) or float(push @ inward) > g.recovery_inward_cos):
                continue
            lim = self._max_offset(box, face)
            for offset in (0.0, -0.5 * lim, 0.5 * lim, -lim, lim):  # the middle first
                contact = Contact(face, offset)
                touches = self._touches_others(box, contact, others)
                if touches is None or touches:
                    continue
                weight = math.exp(g.recovery_preference * float(push @ preferred))
                cands.append((weight * (1.0 - g.recovery_offcentre_penalty * abs(offset) / lim), contact))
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
