"""Grouping expert: push the source block next to the target block, side by side and aligned.

The goal pose puts the source's centre beside one of the target's long sides, a small gap away,
with the target's yaw (mod pi); the sim's predicate asks for centres within ``grouping_eps_m``
(5 cm) and yaws within ``grouping_delta_rad`` (15 deg). The expert works as an operator would,
one error at a time, most important first:

1. *turn* (yaw error above ``turn_enter_rad``, until below ``turn_leave_rad``): push a long side
   with a lever arm, the block sliding sideways towards the staging point (unless another block
   or the workspace edge is that way), until the yaw matches the target's (mod pi); a block that
   slides towards the workspace edge while turning is turned from its other long side instead;
2. *transport*: push the block, its yaw held, along a clear route (around the other blocks and the
   target, well inside the workspace) to a staging point out from the slot; with the yaw held the
   block can only travel along its own axes, so it is pushed along the axis nearest the route
   (kept with hysteresis, never one that sweeps it into another block) and zig-zags along a route
   off its axes; where the EE cannot reach the face that pushes it along that axis (near the
   workspace edge), a short *reposition* push on a reachable face first brings that face within
   reach (:mod:`upp.sim.experts.reposition`); where no such push exists (the block's end at the
   edge, its long axis towards it), a *detour*: the block is turned with its long side to the
   edge, transported so, and turned back once both its ends are within reach;
3. *pursue*: once the block is out from the slot and within a funnel around the approach line
   (the line out from the slot along the way in) with nothing in the way (and, on an end
   approach, its trailing end within the EE's reach), push it towards a point ``lookahead_m``
   ahead on that line, correcting the yaw on the way (on an end approach a block still turned
   pursues a line moved out by the reach of its leading corner, which would otherwise catch the
   target's end); a block pursued out of the funnel's edge is kept on its way in a little longer
   (at that edge, pursuit and transport would take turns and the block stand still);
4. *press*: on the line and close, push it into the slot, aimed short by the reach of its leading
   corner while still turned; flush contact with the target's side finishes the alignment.

Two rules watch the pair's centre distance, and act only once it has stalled (on the scenes where
the block's own pushes work they never do): the predicate asks only for the pair's centres and yaws,
not which block moved, so

5. *fetch*: a block lying beside the target, aligned, but offset along it (its pushing face out of
   reach at the edge, or each press carrying the target along) gets the *target* pushed to it,
   end-on along its long axis (:mod:`upp.sim.experts.fetch`);
6. *swap*: after a longer stall (the block wedged at the edge or against a neighbour, every push
   failing), the two change roles once: the target is brought to the block by the same modes
   (the expert's ``mover`` and ``anchor``, the source and the target until then).

A turn does not begin again where one already began (``turn_again_m``): there the push after it
and the turn were undoing each other, the block sliding to and fro.

The way in (:class:`~upp.sim.experts.approach.Approach`, costed by
:class:`~upp.sim.experts.approach.WayIns`) is straight in along a side's normal, the block broadside, or, when
the area out from both sides is crowded or off the workspace, sliding along the target from beyond
one of its ends, the block end-on. The one whose staging point the block reaches by the shortest
clear route is taken (crowded ones cost more, ones that no clear route reaches or whose staging
point leaves the EE no room behind the block much more, end approaches a little more; a near tie
between the sides is broken at random), re-chosen if it becomes crowded or proves blocked (the
block reached its staging point and its lane was still refused), and given up for another one that
the block already lies on (near that one's slot, its lane clear); the slot's position along the
target is drawn per episode from the expert's seeded generator, so demonstrations vary.

Each mode has its handler (``_on_turn``, ``_on_transport``, ...); :meth:`GroupingExpert.intent`
picks the mode each tick and calls it. The tuned numbers are ``ExpertConfig.grouping``
(:class:`~upp.sim.experts.config.GroupingConfig`, its ways in and repositioning pushes nested).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from upp.sim.experts.approach import APPROACHES, Approach, WayIns
from upp.sim.experts.base import PushingExpert
from upp.sim.experts.config import GroupingMode, Phase, PushIntent
from upp.sim.experts.contact import END_FACES, Contact, ee_pose_at, face_normal
from upp.sim.experts.fetch import Fetch, fetch_push
from upp.sim.experts.planner import path_length
from upp.sim.experts.reposition import Reposition, detour_yaw, plan_reposition, pushing_face
from upp.sim.experts.state import PlanarState
from upp.sim.geometry import Box, angle_diff_mod_pi, box_gap, perp, unit


@dataclass
class _Tick:
    """What one tick of :meth:`GroupingExpert.intent` sees: the target and source blocks, the
    chosen approach's slot ``goal`` (2,) and the unit direction ``way_out`` (2,) of its way in, its
    ``staging`` point (2,), the yaw error ``turn`` (rad) and, once the block is found on its way
    in, its distances ``out`` from the slot and ``lateral`` across the line (m); ``fetch``, the
    target's push while it is fetched."""

    tgt: Box
    src: Box
    goal: np.ndarray
    way_out: np.ndarray
    staging: np.ndarray
    turn: float
    out: float = 0.0
    lateral: float = 0.0
    fetch: Fetch | None = None


class GroupingExpert(PushingExpert):
    """Bring the source block beside the target block with the same yaw (mod pi)."""

    task_name = "grouping"
    guards_shoving = True

    def on_reset(self, state: PlanarState) -> None:
        assert self.task is not None and self.task.target_index is not None
        # The block brought (the mover) and the one it is brought to (the anchor): the source and
        # the target, until a stalled episode swaps them (``GroupingConfig.swap_stall_ticks``).
        self.mover, self.anchor = self.source, self.task.target_index
        g = self.cfg.grouping
        self.shift_m = float(self.rng.uniform(-g.slot_shift_m, g.slot_shift_m))
        self._pushed = self.mover  # the anchor while fetching it (``GroupingMode.FETCH``)
        self.fetches, self.fetch_ticks, self.swaps = 0, 0, 0
        self.best_pair_m, self.pair_stall = math.inf, 0  # the pair's closest distance, ticks since
        self._start_leg(state)

    def _start_leg(self, state: PlanarState) -> None:
        """Choose the mover's way in to its slot beside the anchor, the modes' state afresh."""
        tgt, src = state.box(self.anchor), state.box(self.mover)
        near_side = 1.0 if float((src.center - tgt.center) @ tgt.axes[1]) >= 0 else -1.0
        g = self.cfg.grouping
        self.ways = WayIns(
            self.workspace,
            self.footprint,
            self.mover,
            self.anchor,
            self.shift_m,
            self.rng,
            g.approach,
            self.cfg.route,
        )
        # The approach whose staging point the block reaches by the shortest clear route; a near
        # tie between the two sides is broken at random (the near side more often) so that
        # demonstrations vary.
        sides = {side: self.ways.cost(state, Approach(side)) for side in (near_side, -near_side)}
        ends = {
            Approach(side, end): self.ways.rank(state, Approach(side, end))
            for side in (1.0, -1.0)
            for end in (1.0, -1.0)
        }
        best_end = min(ends, key=ends.__getitem__)
        if ends[best_end] < min(sides.values()):
            self.approach = best_end
        elif abs(sides[near_side] - sides[-near_side]) < g.side_tie_m:
            self.approach = Approach(near_side if self.rng.random() < g.near_side_probability else -near_side)
        else:
            self.approach = Approach(min(sides, key=sides.__getitem__))
        self.route: list[np.ndarray] | None = None
        self.blocked: set[Approach] = set()
        self.mode = GroupingMode.UNDECIDED
        self.turn_sign = 1.0
        self.turn_flips = 0  # times the current turn was switched to the other side
        self.transport_axis: int | None = None
        self.reposition: tuple[np.ndarray, Reposition] | None = None  # (start centre (2,), push)
        self.reposition_ticks = 0
        self.repositions = 0
        self.reposition_starts: list[np.ndarray] = []  # block centres (2,) where they began
        self.funnel_kept = 0  # ticks the block was kept on its way in by funnel_keep_m
        self.detour: float | None = None  # the yaw the block is held at on a detour
        self.detours, self.detour_ticks = 0, 0
        self.side_stepping = False
        self.turn_starts: list[np.ndarray] = []  # block centres (2,) where turns began

    @property
    def pushed(self) -> int:
        """The mover, or the anchor while it is fetched (``GroupingMode.FETCH``)."""
        return self._pushed

    def _reconsider(self, state: PlanarState, force: bool = False) -> None:
        """When the chosen approach has become crowded (the target or a neighbour moved), take
        the cheapest one that is not; with ``force`` (the chosen one proved blocked at its
        staging point), the cheapest one not yet blocked, crowded or not."""
        if not force and not self.ways.crowded(state, self.approach):
            return
        options = [a for a in APPROACHES if a not in self.blocked]
        if not options:  # every way in was blocked once: try them all again
            self.blocked = {self.approach}
            options = [a for a in APPROACHES if a != self.approach]
        cost = {a: self.ways.rank(state, a) for a in options}
        best = min(cost, key=cost.__getitem__)
        if best != self.approach and (force or not self.ways.crowded(state, best)):
            self.stats.count("approach_changed")
            self.approach = best
            self.route, self.transport_axis = None, None

    # ----------------------------------------------------------------- intent
    def intent(self, state: PlanarState) -> PushIntent:
        """The push of this tick's mode: :meth:`_next_mode` picks the mode (the most important
        error first), then that mode's handler says how the block should move."""
        if self._swap_due():
            self._swap(state)
        tick = self._observe(state)
        self._watch_pair(tick)
        handlers: dict[GroupingMode, Callable[[PlanarState, _Tick], PushIntent]] = {
            GroupingMode.FETCH: self._on_fetch,
            GroupingMode.TURN: self._on_turn,
            GroupingMode.PRESS: self._on_press,
            GroupingMode.PURSUE: self._on_pursue,
            GroupingMode.REPOSITION: self._on_reposition,
            GroupingMode.TRANSPORT: self._on_transport,
        }
        mode = self._next_mode(state, tick)
        self._hand_over(state, self.anchor if mode == GroupingMode.FETCH else self.mover)
        return handlers[mode](state, tick)

    def _observe(self, state: PlanarState) -> _Tick:
        """The blocks, the chosen approach's slot and staging point, and the yaw error this tick
        (on a detour, the error from the detour's yaw; counts the detour's ticks)."""
        tgt, src = state.box(self.anchor), state.box(self.mover)
        goal, way_out = self.ways.slot(state, self.approach)
        staging = goal + way_out * self.ways.staging_m(self.approach)
        turn = angle_diff_mod_pi(self._reference_yaw(src, tgt.theta), src.theta)
        return _Tick(tgt, src, goal, way_out, staging, turn)

    def _next_mode(self, state: PlanarState, tick: _Tick) -> GroupingMode:
        """This tick's mode, one error at a time: a yaw error beyond the turn's bounds (``TURN``,
        with hysteresis); the block on its way in (``PRESS`` close to the slot, else ``PURSUE``;
        an approach the block already lies on is adopted, filling in ``tick``'s slot and its
        distances out from it and across its line); a repositioning push under way
        (``REPOSITION``); else ``TRANSPORT``. ``self.mode`` still holds the last tick's mode (the
        handlers set it)."""
        g = self.cfg.grouping
        tick.fetch = self._fetch(state, tick)
        if tick.fetch is not None:
            return GroupingMode.FETCH
        turn, src = abs(tick.turn), tick.src
        if self.mode == GroupingMode.TURN and turn > g.turn_leave_rad:
            return GroupingMode.TURN
        if turn > g.turn_enter_rad and not self._turned_here(src):
            return GroupingMode.TURN
        ready, tick.out, tick.lateral = (
            self._on_way_in(state, src) if self.detour is None else (False, 0.0, 0.0)
        )
        if not ready and self.detour is None and self._adopt(state, src):
            tick.goal, tick.way_out = self.ways.slot(state, self.approach)
            ready, tick.out, tick.lateral = self._ready(state, src, self.approach)
        if ready:
            close = tick.out < g.press_out_m and abs(tick.lateral) < g.press_along_m
            return GroupingMode.PRESS if close else GroupingMode.PURSUE
        return GroupingMode.REPOSITION if self.mode == GroupingMode.REPOSITION else GroupingMode.TRANSPORT

    def _turned_here(self, src: Box) -> bool:
        """Whether a turn already began within ``turn_again_m`` of the block's centre: the turn and
        the push after it are undoing each other there (see ``GroupingConfig.turn_again_m``)."""
        again_m = self.cfg.grouping.turn_again_m
        return any(float(np.linalg.norm(src.center - p)) < again_m for p in self.turn_starts)

    def _watch_pair(self, tick: _Tick) -> None:
        """Count the ticks since the pair's centre distance last fell by ``fetch.stall_m``."""
        pair_m = float(np.linalg.norm(tick.src.center - tick.tgt.center))
        if pair_m < self.best_pair_m - self.cfg.grouping.fetch.stall_m:
            self.best_pair_m, self.pair_stall = pair_m, 0
        else:
            self.pair_stall += 1

    def _fetch(self, state: PlanarState, tick: _Tick) -> Fetch | None:
        """The fetch of the target to go on with (or, the pair's distance stalled, to start; see
        :mod:`upp.sim.experts.fetch`), None when there is none: the pair does not qualify, the
        fetch has lasted ``fetch.ticks``, or ``fetch.max_fetches`` were made."""
        f = self.cfg.grouping.fetch
        fetching = self.mode == GroupingMode.FETCH
        if fetching and self.fetch_ticks >= f.ticks:
            self.stats.count("fetch_timeout")
            return None
        if not fetching and (self.pair_stall < f.stall_ticks or self.fetches >= f.max_fetches):
            return None
        others = state.boxes(exclude=(self.anchor,))  # (the mover included: the pads must clear it)
        rest = state.boxes(exclude=(self.anchor, self.mover))

        def reachable(box: Box, face: int) -> bool:
            return self._face_reachable(box, face, others)

        def sweep_clear(box: Box) -> bool:
            gap = f.sweep_gap_m
            return self.workspace.contains(box.center) and all(box_gap(box, o) > gap for o in rest)

        # (once under way, only the pair's geometry is checked: the pusher itself stands at the end)
        checks = (None, None) if fetching else (reachable, sweep_clear)
        push = fetch_push(tick.tgt, tick.src, self.cfg.grouping.approach.gap_m, f, *checks)
        if push is not None and not fetching:
            self.stats.count("fetch")
            self.fetches, self.fetch_ticks = self.fetches + 1, 0
        return push

    def _swap_due(self) -> bool:
        """Whether the pair's distance has stalled for ``swap_stall_ticks`` (and ``max_swaps`` are
        not used up, and no fetch is under way)."""
        g = self.cfg.grouping
        idle = self.mode != GroupingMode.FETCH
        return idle and self.swaps < g.max_swaps and self.pair_stall >= g.swap_stall_ticks

    def _swap(self, state: PlanarState) -> None:
        """Bring the anchor to the mover instead (see ``GroupingConfig.swap_stall_ticks``): the two
        change roles and a new way in is chosen."""
        self.stats.count("swapped")
        self.swaps += 1
        self.mover, self.anchor = self.anchor, self.mover
        self._hand_over(state, self.mover)
        self._start_leg(state)

    def _hand_over(self, state: PlanarState, block: int) -> None:
        """Let the push machine push ``block`` from now on (the target while fetching it, else the
        source): a push under way backs off, a planned contact is dropped."""
        if block == self._pushed:
            return
        if self.phase == Phase.PUSH:
            self._start_retreat(state, "handed_over")
        self.plan, self.recovery_from, self.recover_next = None, None, False
        self.avoid_faces = set()
        self._pushed = block
        self.best_pair_m, self.pair_stall = math.inf, 0

    def _on_fetch(self, state: PlanarState, tick: _Tick) -> PushIntent:
        """``FETCH``: push the target end-on along its long axis until level with the source."""
        push = tick.fetch
        assert push is not None  # (``_next_mode`` picked the mode on it)
        self.mode, self.route = GroupingMode.FETCH, None
        self.fetch_ticks += 1
        g = self.cfg.grouping
        progress = push.distance_m + g.turn_progress_m_per_rad * abs(push.turn_rad)
        return PushIntent(push.direction, g.press_speed_m_s, progress, push.turn_rad)

    def _on_turn(self, state: PlanarState, tick: _Tick) -> PushIntent:
        """``TURN``: push a long side with a lever arm, the block sliding sideways. Entering the
        mode picks the side (towards the staging point where there is room, :meth:`_turn_sign`);
        a turn sliding the block towards the workspace edge switches to the other side."""
        g, src = self.cfg.grouping, tick.src
        if self.mode != GroupingMode.TURN:
            self.mode, self.turn_flips = GroupingMode.TURN, 0
            self.turn_sign = self._turn_sign(state, src, tick.staging)
            self.turn_starts.append(src.center)
        elif self.turn_flips < g.turn_flips_max and self._turn_runs_off(src):
            self.stats.count("turn_flipped")
            self.turn_sign, self.turn_flips = -self.turn_sign, self.turn_flips + 1
        progress = g.turn_progress_m_per_rad * abs(tick.turn)
        return PushIntent(self.turn_sign * src.axes[1], g.turn_speed_m_s, progress, tick.turn, True)

    def _on_press(self, state: PlanarState, tick: _Tick) -> PushIntent:
        """``PRESS``: on the line and close to the slot, push the block in (:meth:`_press`)."""
        self.route = None
        self.mode = GroupingMode.PRESS
        return self._press(tick.src, tick.goal, tick.way_out, tick.out, tick.lateral, tick.turn)

    def _on_pursue(self, state: PlanarState, tick: _Tick) -> PushIntent:
        """``PURSUE``: follow the block along its way in (:meth:`_pursue`), on an end approach along
        a line kept clear of the target's end (:meth:`_corner_clearance`), first stepping the
        block sideways onto it where its leading end is about to reach the target's
        (:meth:`_side_step`)."""
        self.route = None
        self.mode = GroupingMode.PURSUE
        src, turn = tick.src, tick.turn
        shift = self._corner_clearance(tick.tgt, src, turn)
        lateral = tick.lateral - float(shift @ perp(tick.way_out))
        step = self._side_step(tick.tgt, src, tick.goal + shift, tick.out, turn)
        return step or self._pursue(src, tick.goal + shift, tick.way_out, tick.out, lateral, turn)

    def _on_reposition(self, state: PlanarState, tick: _Tick) -> PushIntent:
        """``REPOSITION``: the repositioning push under way; once it is done (or given up), the
        transport resumes in the same tick."""
        step = self._repositioning(tick.src, tick.turn)
        return step if step is not None else self._on_transport(state, tick)

    def _on_transport(self, state: PlanarState, tick: _Tick) -> PushIntent:
        """``TRANSPORT``: along a clear route to the staging point, the yaw held (the block pushed
        along its own axes, :meth:`_along_axis`), first freeing a face the EE cannot reach
        (:meth:`_free_axis_face`). Entering the mode plans a new route and reconsiders the way
        in; a block at its staging point whose way in is still refused gives that way in up."""
        src = tick.src
        if self.mode != GroupingMode.TRANSPORT:
            self.mode, self.route = GroupingMode.TRANSPORT, None  # (re-)enter: plan a new route
            self.transport_axis = None
            self._reconsider(state)
        elif self.detour is None and np.linalg.norm(src.center - tick.staging) < self.cfg.grouping.staged_m:
            # At the staging point and its way in still refused: give it up, take another.
            self.stats.count("staging_blocked")
            self.blocked.add(self.approach)
            self._reconsider(state, force=True)
        goal, way_out = self.ways.slot(state, self.approach)
        staging = goal + way_out * self.ways.staging_m(self.approach)
        route_intent = self._transport(state, staging)
        intent = self._along_axis(state, src, route_intent, tick.turn)
        return self._free_axis_face(state, src, route_intent.direction, tick.turn) or intent

    def _on_way_in(self, state: PlanarState, src: Box) -> tuple[bool, float, float]:
        """:meth:`WayIns.ready` of the chosen approach, a block being pursued kept on it within
        ``funnel_keep_m`` more of the funnel for ``funnel_keep_ticks`` ticks at most."""
        g = self.cfg.grouping
        ready = self._ready(state, src, self.approach)
        if ready[0] or self.mode not in (GroupingMode.PURSUE, GroupingMode.PRESS):
            self.funnel_kept = 0
            return ready
        kept = self._ready(state, src, self.approach, g.funnel_keep_m)
        if not kept[0] or self.funnel_kept >= g.funnel_keep_ticks:
            return ready
        self.funnel_kept += 1
        return kept

    def _ready(
        self, state: PlanarState, src: Box, approach: Approach, slack_m: float = 0.0
    ) -> tuple[bool, float, float]:
        """:meth:`WayIns.ready`, and on an end approach the EE able to reach the block's trailing
        end, the only face that pushes it along the way in: with that end beyond the workspace
        edge or hidden by a neighbour, the pursuit would push the block to and fro across the line
        from its long sides without bringing it in; the transport frees the end first (a
        repositioning push or a detour). Not within ``press_out_m`` of the slot, where a press on
        any face (obliquely, the block's corner against the target's side) still brings it in."""
        ready, out, lateral = self.ways.ready(state, src, approach, slack_m)
        if ready and approach.end and out >= self.cfg.grouping.press_out_m:
            way_out = approach.direction(state.box(self.anchor))
            trailing = 0 if float(src.axes[0] @ way_out) > 0 else 2  # (face 0's normal: +long axis)
            ready = self._face_reachable(src, trailing, state.boxes(exclude=(self.mover,)))
        return ready, out, lateral

    def _free_axis_face(
        self, state: PlanarState, src: Box, route_dir: np.ndarray, turn: float
    ) -> PushIntent | None:
        """When the EE cannot reach the face that pushes the block along its transport axis,
        start a repositioning push that brings it within reach (see
        :mod:`upp.sim.experts.reposition`), or where none does, a detour (:meth:`_start_detour`);
        None when the face is reachable or neither applies."""
        if self.transport_axis is None:
            return None
        g = self.cfg.grouping
        others = state.boxes(exclude=(self.mover,))

        def reachable(box: Box, face: int) -> bool:
            return self._face_reachable(box, face, others)

        def sweep_clear(box: Box) -> bool:
            inside = self.workspace.contains(box.center)
            return inside and all(box_gap(box, o) > g.sweep_gap_m for o in others)

        if reachable(src, pushing_face(self.transport_axis)):
            return None
        push = None
        again = any(np.linalg.norm(src.center - p) < g.reposition.again_m for p in self.reposition_starts)
        if self.repositions < g.reposition.max_pushes and not again:
            # (not again where an earlier one began: the transport pushed it back there)
            push = plan_reposition(src, self.transport_axis, reachable, sweep_clear, route_dir, g.reposition)
        if push is None:
            return self._start_detour(state, src, pushing_face(self.transport_axis))
        self.stats.count("reposition")
        self.repositions += 1
        self.reposition_starts.append(src.center)
        self.mode, self.reposition, self.reposition_ticks = GroupingMode.REPOSITION, (src.center, push), 0
        return self._repositioning(src, turn)

    def _start_detour(self, state: PlanarState, src: Box, face: int) -> PushIntent | None:
        """Where the block's end ``face`` is beyond the EE's reach at the workspace edge and no
        repositioning push frees it, turn the block with its long side to that edge (the
        transport then brings it away broadside, :meth:`_reference_yaw` ends the detour); None
        (no detour) for a long side, an end out of reach for other reasons, or when
        ``max_detours`` detours were made."""
        max_detours = self.cfg.grouping.reposition.max_detours
        if self.detour is not None or self.detours >= max_detours or face not in END_FACES:
            return None
        lim = self._max_offset(src, face)
        if any(self._pre_contact(src, Contact(face, s)) is not None for s in (0.0, -lim, lim)):
            return None  # (within reach of the edge: a neighbour is in the way)
        reach_m = self.footprint.radius_m + self.cfg.standoff_m
        self.detour = detour_yaw(src, face_normal(src, face), self.workspace, reach_m)
        self.detours, self.detour_ticks = self.detours + 1, 0
        self.stats.count("detour")
        self.mode, self.route, self.transport_axis = GroupingMode.UNDECIDED, None, None
        return self.intent(state)

    def _reference_yaw(self, src: Box, target_yaw: float) -> float:
        """The yaw the block is brought to: the target's, or on a detour the detour's, until the
        EE would reach both ends of the block turned back to the target's yaw where it is now
        (or ``detour_ticks`` have passed). Called once a tick: it counts the detour's ticks."""
        if self.detour is None:
            return target_yaw
        r = self.cfg.grouping.reposition
        self.detour_ticks += 1
        back = src.moved(src.x, src.y, target_yaw)
        standoff = self.cfg.standoff_m + r.detour_room_m
        in_reach = all(
            self.workspace.contains(ee_pose_at(back, Contact(face, 0.0), self.footprint, standoff)[0])
            for face in END_FACES
        )
        if in_reach or self.detour_ticks > r.detour_ticks:
            self.stats.count("detour_done" if in_reach else "detour_timeout")
            self.detour = None
            return target_yaw
        return self.detour

    def _face_reachable(self, box: Box, face: int, others: list[Box]) -> bool:
        """Whether the EE can push ``face`` of ``box`` somewhere along it: the pre-contact pose
        inside the workspace and the pads clear of the ``others``."""
        lim = self._max_offset(box, face)
        offsets = (0.0, -0.5 * lim, 0.5 * lim, -lim, lim)
        return any(self._touches_others(box, Contact(face, s), others) is False for s in offsets)

    def _repositioning(self, src: Box, turn: float) -> PushIntent | None:
        """The repositioning push under way, its yaw held; None once it is done (or given up),
        the transport then resuming along a new route."""
        if self.reposition is not None and self.reposition_ticks < self.cfg.grouping.reposition.push_ticks:
            start, push = self.reposition
            moved_m = float((src.center - start) @ push.direction)
            if moved_m < push.distance_m:
                self.reposition_ticks += 1
                return PushIntent(push.direction, self.cfg.engage_speed_m_s, push.distance_m - moved_m, turn)
        if self.reposition is not None:
            # Transport resumes along a new route, pushed along the axis just freed (taken again
            # at once, the block was carried back to where that face was out of reach).
            self.transport_axis = self.reposition[1].freed_axis
        self.reposition, self.mode, self.route = None, GroupingMode.TRANSPORT, None
        return None

    def _along_axis(self, state: PlanarState, src: Box, intent: PushIntent, turn: float) -> PushIntent:
        """``intent`` with the yaw kept: pushed along one of the block's own axes (a face straight
        on), the one nearest the wanted direction, kept until the direction turns well away from
        it (no face flip-flop); never an axis that sweeps the block into another one (the target
        included). A block held at its yaw can only travel along its axes, so a route off them
        is followed in a zig-zag (as an operator does)."""
        g = self.cfg.grouping
        axes = [src.axes[0], src.axes[1], -src.axes[0], -src.axes[1]]
        cos = [float(a @ intent.direction) for a in axes]
        clear = [
            c > g.axis_min_cos and self._sweep_clear(state, src, a) for a, c in zip(axes, cos, strict=True)
        ]
        keep = self.transport_axis
        if keep is None or cos[keep] < math.cos(g.axis_keep_rad) or not clear[keep]:
            options = [k for k in range(4) if clear[k]]
            if not options:  # every axis towards the aim is blocked: steer round freely
                self.transport_axis = None
                return intent
            self.transport_axis = max(options, key=cos.__getitem__)
        return PushIntent(axes[self.transport_axis], intent.speed_m_s, intent.progress_m, turn)

    def _press(
        self, src: Box, goal: np.ndarray, way_out: np.ndarray, out: float, lateral: float, turn: float
    ) -> PushIntent:
        """Push the block into the slot, turning it to the target's yaw. A block still turned
        from the target by ``turn`` reaches ``half_length * |sin(turn)|`` further towards it
        (its corner leads), so it is aimed that much short of the slot: the corner touches the
        target's side and the block turns flush against it instead of shoving the target."""
        g = self.cfg.grouping
        short = 0.0 if self.approach.end else src.half_length_m * abs(math.sin(turn))
        # Never away from the target: a block already that close is pressed gently on (its
        # corner against the target's side turns it flush).
        to = -way_out * max(out - short, g.press_min_m) - perp(way_out) * lateral
        direction = unit(to)
        progress = max(out - short, 0.0) + abs(lateral) + g.turn_progress_m_per_rad * abs(turn)
        return PushIntent(direction, g.press_speed_m_s, progress, turn, sides_only=not self.approach.end)

    def _pursue(
        self, src: Box, goal: np.ndarray, way_out: np.ndarray, out: float, lateral: float, turn: float
    ) -> PushIntent:
        """Push the block towards a point ``lookahead_m`` ahead on the approach line (out from
        ``goal`` along the way in, not closer than half ``press_out_m``), turning it to the
        target's yaw (mod pi) on the way."""
        g = self.cfg.grouping
        aim = goal + way_out * max(out - g.lookahead_m, g.press_out_m * 0.5)
        to = aim - src.center
        direction = unit(to) if np.linalg.norm(to) > 1e-4 else -way_out
        speed = float(
            np.clip(
                g.route_speed_base_m_s + g.route_speed_gain_per_s * out,
                g.route_speed_min_m_s,
                self.cfg.push_speed_m_s,
            )
        )
        return PushIntent(direction, speed, out + abs(lateral) + g.turn_progress_m_per_rad * abs(turn), turn)

    def _side_step(
        self, tgt: Box, src: Box, line_goal: np.ndarray, out: float, turn: float
    ) -> PushIntent | None:
        """On an end approach, the push that moves the block sideways, away from the target, onto
        its line through ``line_goal`` before its leading end reaches the target's end (see
        ``GroupingConfig.side_step_look_m``); None when it is on its line (or not about to reach
        that end)."""
        stepping, self.side_stepping = self.side_stepping, False
        if not self.approach.end:
            return None
        g = self.cfg.grouping
        away = self.approach.side * tgt.axes[1]
        toward_m = float((line_goal - src.center) @ away)  # the block's offset towards the target
        target_end_m = tgt.half_length_m - self.approach.end * self.ways.shift_m  # (from the slot)
        end_gap_m = out - src.half_length_m - target_end_m
        if toward_m <= g.side_step_m or not -g.side_step_m < end_gap_m < g.side_step_look_m:
            return None
        if not stepping:
            self.stats.count("side_step")
        self.side_stepping = True
        return PushIntent(away, g.press_speed_m_s, toward_m, turn, sides_only=True)

    def _corner_clearance(self, tgt: Box, src: Box, turn: float) -> np.ndarray:
        """The shift (2,) of an end approach's line out from the target's side that keeps the
        leading corner of the block, still turned by ``turn``, ``end_clear_m`` clear of the target
        (see ``GroupingConfig.end_clear_m``, ``end_shift_max_m``); zero for a broadside approach
        or a block turned little enough."""
        if not self.approach.end:
            return np.zeros(2)
        g = self.cfg.grouping
        reach_m = src.half_length_m * abs(math.sin(turn)) - src.half_width_m * (1.0 - math.cos(turn))
        shift_m = float(np.clip(reach_m - g.approach.gap_m + g.end_clear_m, 0.0, g.end_shift_max_m))
        return self.approach.side * tgt.axes[1] * shift_m

    def _adopt(self, state: PlanarState, src: Box) -> bool:
        """Take the approach (not yet blocked) on whose way in the block already lies, at most
        ``adopt_out_m`` out from its slot (the nearest); whether one was taken."""
        near: tuple[float, Approach] | None = None
        for approach in APPROACHES:
            if approach == self.approach or approach in self.blocked:
                continue
            ready, out, _ = self._ready(state, src, approach)
            if ready and out < self.cfg.grouping.adopt_out_m and (near is None or out < near[0]):
                near = (out, approach)
        if near is None:
            return False
        self.stats.count("approach_adopted")
        self.approach = near[1]
        self.route, self.transport_axis = None, None
        return True

    def alternative_intent(self, state: PlanarState) -> PushIntent | None:
        """Turning: if the preferred side cannot be reached, turn the block from the other one;
        pressing: if no long side suits, push on any face."""
        if self.mode == GroupingMode.TURN:
            self.turn_sign = -self.turn_sign
            return self.intent(state)
        if self.mode == GroupingMode.PRESS:
            intent = self.intent(state)
            return PushIntent(intent.direction, intent.speed_m_s, intent.progress_m, intent.rotation_rad)
        return None

    def _transport(self, state: PlanarState, staging: np.ndarray) -> PushIntent:
        """Follow a route (around the other blocks and the target) to the staging point."""
        g = self.cfg.grouping
        p = state.object_poses[self.mover, :2]
        if not self.route:
            self.route = self.ways.route(state, staging) or [staging]
        self.route[-1] = staging  # the target may have moved a little
        while len(self.route) > 1 and np.linalg.norm(self.route[0] - p) < g.switch_m:
            self.route.pop(0)
        remaining = path_length(p, np.array(self.route))
        to = self.route[0] - p
        direction = unit(to) if np.linalg.norm(to) > 1e-4 else unit(staging - p + 1e-9)
        speed = float(
            np.clip(
                g.route_speed_base_m_s + g.route_speed_gain_per_s * remaining,
                g.route_speed_min_m_s,
                self.cfg.push_speed_m_s,
            )
        )
        return PushIntent(direction, speed, progress_m=remaining + self.ways.staging_m(self.approach))

    def _sweep_clear(self, state: PlanarState, src: Box, direction: np.ndarray) -> bool:
        """Whether the block can travel ``sweep_m`` along ``direction`` (its yaw held) without
        coming within ``sweep_gap_m`` of another block."""
        g = self.cfg.grouping
        others = state.boxes(exclude=(self.mover,))
        path = [src.center + direction * d for d in np.linspace(g.sweep_start_m, g.sweep_m, g.sweep_samples)]
        return all(box_gap(src.moved(*c, src.theta), o) > g.sweep_gap_m for c in path for o in others)

    def _turn_runs_off(self, src: Box) -> bool:
        """Whether the block being turned slides towards the workspace edge (see
        ``GroupingConfig.turn_edge_look_m``) while turning it from its other side would slide it
        back inwards."""
        g = self.cfg.grouping
        region = self.workspace.shrunk(g.approach.edge_margin_m)
        slide = self.turn_sign * src.axes[1] * g.turn_edge_look_m
        return not region.contains(src.center + slide) and region.contains(src.center - slide)

    def _turn_sign(self, state: PlanarState, src: Box, aim: np.ndarray) -> float:
        """Which way (+-1 along the block's short axis) to push a block being turned: towards
        ``aim`` (turning on the way), unless that way is blocked by another block or the edge."""
        g = self.cfg.grouping
        toward = 1.0 if float(src.axes[1] @ (aim - src.center)) >= 0 else -1.0
        region = self.workspace.shrunk(g.approach.edge_margin_m)
        others = state.boxes(exclude=(self.mover,))
        room = np.linspace(g.turn_room_start_m, g.turn_room_m, g.turn_room_samples)
        for sign in (toward, -toward):
            path = [src.center + sign * src.axes[1] * d for d in room]
            if region.contains(path[-1]) and all(
                box_gap(src.moved(*c, src.theta), o) > g.turn_room_gap_m for c in path for o in others
            ):
                return sign
        return toward
