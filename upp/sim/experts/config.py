"""Settings of the experts and the per-tick request a skill makes of the shared push machine.

:class:`ExpertConfig` holds the push machine's settings (motion, contact choice, re-planning) and,
one frozen dataclass per concern, the tuned numbers of the rest: :class:`ContactConfig` (contact
sampling), :class:`EdgeGuardConfig` (the workspace-edge and shove guards, recovery pushes),
:class:`RouteConfig` (block routes), :class:`DisplacementConfig`, :class:`SingulationConfig`, and
:class:`GroupingConfig` with its ways in (:class:`ApproachConfig`) and its repositioning pushes
and detours (:class:`RepositionConfig`). Hydra exposes them as the ``expert`` group, nested as
here: ``expert.grouping.turn_enter_rad=0.5``, ``expert.grouping.approach.gap_m=0.006``.

Every number must be finite and positive unless its class lists it in ``_MAY_BE_ZERO`` (then
>= 0); those in ``_AT_MOST_ONE`` (shares, cosines, probabilities) must also be <= 1. A bad value
is a ValueError naming the key as it is overridden (``expert.grouping.turn_enter_rad must be
...``).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from enum import StrEnum
from typing import ClassVar

import numpy as np

from upp import validate


class _Checked:
    """Checks the numbers of a config dataclass (see the module docstring) after ``__init__``."""

    _KEY: ClassVar[str] = ""
    """The config's key under Hydra's root (``expert.grouping``), used in error messages."""
    _MAY_BE_ZERO: ClassVar[frozenset[str]] = frozenset()
    _AT_MOST_ONE: ClassVar[frozenset[str]] = frozenset()

    def __post_init__(self) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            key, value, hint = f"{self._KEY}.{f.name}", getattr(self, f.name), hints[f.name]
            if dataclasses.is_dataclass(hint):
                if not isinstance(value, hint):
                    raise TypeError(f"{key} must be of type {hint.__name__}, got {value!r}")
                continue  # (checked by its own __post_init__)
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                zero = f.name in self._MAY_BE_ZERO
                if hint is int:
                    validate.integer(key, v, 0 if zero else 1)
                else:
                    v = validate.number(key, v, 0.0 if zero else None, positive=not zero)
                if f.name in self._AT_MOST_ONE and v > 1.0:
                    bound = ">= 0" if zero else "> 0"
                    raise ValueError(f"{key} must be a finite number {bound} and <= 1, got {value!r}")


@dataclass(frozen=True)
class ContactConfig(_Checked):
    """Where on the block the pads go: the pre-contact pose, the contact's room on a face and how
    candidate contacts are sampled (``PushingExpert``'s contact planning)."""

    _KEY: ClassVar[str] = "expert.contact"
    _AT_MOST_ONE: ClassVar[frozenset[str]] = frozenset(
        {"near_standoff_share", "close_standoff_share", "avoid_face_weight", "touch_weight"}
    )

    near_standoff_share: float = 0.6
    close_standoff_share: float = 0.3
    """Where the workspace edge leaves no room for the full ``standoff_m`` behind a face, the
    pre-contact pose moves in to these shares of it (the near one first) before giving the face up."""
    face_end_margin_m: float = 0.006
    """The contact's centre line keeps this far inside the face's ends: the pads stay on the face
    instead of catching its corner and spinning the block."""
    min_offset_range_m: float = 0.004
    """A face about as narrow as the contact still leaves the contact this much play either side of
    its middle (steering needs some lever arm)."""
    jitter_samples: int = 3
    """Contacts sampled per face around the offset the intent asks for (varied contacts)."""
    spread_samples: int = 5
    """Contacts spread evenly along a face when none near the asked-for offset is free (part of the
    face pressed against a neighbour or out of reach)."""
    avoid_face_weight: float = 0.2
    """Sampling weight factor of the face whose push just stalled, so that another face is tried first."""
    touch_weight: float = 0.05
    """Sampling weight factor of a contact whose pads touch another block (allowed only where the
    skill may touch others): a last resort in a touching cluster."""
    tight_transit_margin_m: float = 1e-3
    """Margin beyond the footprint's circle of the tighter transit path, tried when none keeps
    ``transit_margin_m``: the EE still clears every block at any yaw."""


@dataclass(frozen=True)
class EdgeGuardConfig(_Checked):
    """The push machine's guards at the workspace edge and its recovery pushes: no push that leaves
    the block where no face brings it back, none that shoves another block off the workspace.
    (Not :class:`upp.runtime.guard.GuardConfig`, the runtime's action guard.)"""

    _KEY: ClassVar[str] = "expert.edge_guard"
    _AT_MOST_ONE: ClassVar[frozenset[str]] = frozenset(
        {"recovery_cos", "recovery_inward_cos", "recovery_outward_cos", "recovery_offcentre_penalty"}
    )

    edge_band_m: float = 0.06
    """A block whose centre is this close to the workspace edge counts as at the edge: it is pushed
    back towards the centre first when its push stalls there."""
    edge_lookahead_m: float = 0.01
    recovery_cos: float = 0.3
    """A push that drives a block at the edge outwards stops while, ``edge_lookahead_m`` further
    on, the EE could still reach a face that pushes the block back inwards (a component above
    ``recovery_cos``): past that point no contact can bring the block back."""
    shove_m: float = 0.01
    shove_edge_m: float = 0.04
    """A push that has moved another block ``shove_m`` since it began and brought it within
    ``shove_edge_m`` of the workspace edge (or past it), nearer to it than it was, is broken off
    and re-planned: pushed on, the block would be shoved off the reachable table (grouping, whose
    target must stay in reach, asks for this guard)."""
    recovery_inset_m: float = 0.02
    recovery_inward_cos: float = 0.3
    """A recovery push must leave the block this far inside the workspace, unless it pushes it
    inwards (a component above ``recovery_inward_cos`` towards the workspace centre)."""
    recovery_outward_cos: float = 0.2
    """Near the edge, no recovery push points outwards by more than this (cosine to the way out)."""
    recovery_preference: float = 4.0
    """How strongly recovery prefers the push most along the wanted way (weight ``exp(k cos)``)."""
    recovery_offcentre_penalty: float = 0.1
    """Share of its weight a recovery contact at a face's end loses against one at its middle
    (a push off the middle turns the block as well as moving it)."""


@dataclass(frozen=True)
class RouteConfig(_Checked):
    """Routes of a block's centre around the other blocks (displacement, grouping's transport)."""

    _KEY: ClassVar[str] = "expert.route"

    edge_margin_m: float = 0.04
    """Route corners stay this far inside the EE workspace: room for the pusher behind the block."""
    broadside_clearance_m: float = 0.01
    """A route first keeps the block's half length plus this from the other blocks (room for the
    block to travel at any yaw, broadside included) ..."""
    end_on_clearance_m: float = 0.015
    """... and, where no such route exists, its half width plus this (room to travel end-on)."""
    jitter: float = 0.1
    """Relative random cost per route corner: either way round an obstacle when about equal."""


@dataclass(frozen=True)
class DisplacementConfig(_Checked):
    """The displacement expert: following the block's route to the goal point."""

    _KEY: ClassVar[str] = "expert.displacement"

    switch_m: float = 0.03
    """Aim at the next route point once the block's centre is this close to the current one."""
    stray_m: float = 0.05
    """Re-plan the route when the block is this far (beyond ``switch_m``) from its next point: it
    slid off the planned leg, which may no longer be clear."""
    speed_base_m_s: float = 0.02
    speed_gain_per_s: float = 0.6
    speed_min_m_s: float = 0.03
    """Pushing speed ``base + gain * remaining route``, within [``speed_min_m_s``,
    ``push_speed_m_s``]: slow near the goal, so that the block stops on it instead of overshooting."""


@dataclass(frozen=True)
class SingulationConfig(_Checked):
    """The singulation expert: pushing the block out of its cluster."""

    _KEY: ClassVar[str] = "expert.singulation"
    _MAY_BE_ZERO: ClassVar[frozenset[str]] = frozenset({"neighbour_bend"})

    clear_margin_m: float = 0.03
    """Keep pushing until the clearance exceeds the singulation radius by this much (the env ends
    the episode at the radius, so the push does not stop just short of it)."""
    touch_gap_m: float = 0.01
    neighbour_bend: float = 0.0
    """How much the push bends away from neighbours within ``touch_gap_m`` (0: straight along the
    prompted direction)."""
    speed_base_m_s: float = 0.03
    speed_gain_per_s: float = 0.5
    speed_min_m_s: float = 0.03
    """Pushing speed ``base + gain * clearance still missing``, within [``speed_min_m_s``,
    ``push_speed_m_s``]."""


@dataclass(frozen=True)
class ApproachConfig(_Checked):
    """The grouping expert's ways in to the slot beside the target (:mod:`upp.sim.experts.approach`):
    the slot, the staging points, the costs by which a way in is chosen and the funnel in which
    the block counts as on its way in."""

    _KEY: ClassVar[str] = "expert.grouping.approach"

    gap_m: float = 0.004
    """Aimed gap between the two blocks' long sides (flush contact would shove the target)."""
    staging_m: float = 0.07
    """Distance of a broadside way in's staging point out from the slot along the side's normal."""
    staging_end_m: float = 0.10
    """Distance of an end approach's staging point from the slot along the target's long axis (the
    block beside the target, clear beyond its end)."""
    end_cost_m: float = 0.15
    """Extra cost of an end approach (an end-on push steers the block poorly): taken when the sides'
    ways in are crowded or off the workspace."""
    edge_margin_m: float = 0.04
    """The staging point keeps this far inside the EE workspace (room for the pusher behind the
    block); a block being turned keeps its centre as far inside."""
    ee_room_m: float = 0.01
    """Slack beyond the pusher's radius behind the block at the staging point, inside the workspace."""
    crowded_cost_m: float = 0.3
    """Extra cost of a way in whose lane holds another block."""
    off_reach_cost_m: float = 1.0
    """Extra cost of a way in whose staging point is off the reachable workspace (the EE cannot get
    behind the block there, so a block brought there cannot be pushed in): more than a crowded or
    fenced-off way in and than most routes' length costs."""
    route_inset_m: float = 0.03
    """The block's route keeps this much further inside the workspace than displacement's."""
    no_route_cost_m: float = 0.5
    """Extra cost of a way in whose staging point no clear route reaches (the target and its
    neighbours fence it off; the straight line there would shove them along)."""
    line_out_min_m: float = 0.01
    line_out_max_m: float = 0.30
    line_along_m: float = 0.03
    line_funnel: float = 0.8
    """The block is on a broadside way in when it is out from the slot by ``line_out_min_m`` to
    ``line_out_max_m`` and within ``line_along_m + line_funnel * out`` of the line, along the target."""
    lane_margin_m: float = 0.005
    """The block's lane to its slot must be clear of other blocks by this much (less the slack that
    keeps a block being pursued on its way in)."""
    line_along_end_m: float = 0.01
    line_funnel_end: float = 0.3
    """The narrower funnel of an end approach (its line runs beside the target's side, a wider one
    would let the block catch the target's end)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.line_out_min_m < self.line_out_max_m:
            raise ValueError(
                f"{self._KEY}.line_out_min_m must be below line_out_max_m, got "
                f"{self.line_out_min_m!r} and {self.line_out_max_m!r}"
            )


@dataclass(frozen=True)
class RepositionConfig(_Checked):
    """Freeing the face the grouping transport needs when the EE cannot reach it: short
    repositioning pushes (:func:`~upp.sim.experts.reposition.plan_reposition`) and detours (the
    block turned broadside to the edge and back)."""

    _KEY: ClassVar[str] = "expert.grouping.reposition"
    _MAY_BE_ZERO: ClassVar[frozenset[str]] = frozenset({"max_pushes", "max_detours"})

    steps_m: tuple[float, ...] = (0.02, 0.035, 0.05, 0.07)
    """Lengths of the repositioning pushes tried, the shortest first (a short push disturbs least)."""
    sweep_samples: int = 4
    """Poses checked along a candidate push: its sweep must stay clear of the other blocks."""
    max_pushes: int = 4
    """Repositioning pushes per episode, at most (0: none)."""
    again_m: float = 0.04
    """No repositioning push starts this close to where an earlier one did: the transport carried
    the block back there, and the two would go on undoing each other."""
    push_ticks: int = 60
    """A repositioning push that has not finished in this many ticks is given up."""
    max_detours: int = 2
    detour_ticks: int = 250
    """Detours per episode, at most (0: none), and ticks each may last before the block is turned
    back where it is."""
    detour_room_m: float = 0.01
    """A detour ends once the EE, this much beyond the standoff, reaches both ends of the block
    turned back to the target's yaw."""

    def __post_init__(self) -> None:
        try:
            steps = tuple(self.steps_m)  # (Hydra hands over a list)
        except TypeError:
            raise ValueError(
                f"{self._KEY}.steps_m must be a sequence of lengths, got {self.steps_m!r}"
            ) from None
        if not steps:
            raise ValueError(f"{self._KEY}.steps_m must hold at least one length, got {self.steps_m!r}")
        object.__setattr__(self, "steps_m", steps)
        super().__post_init__()


@dataclass(frozen=True)
class FetchConfig(_Checked):
    """Bringing the target the last centimetres (``GroupingMode.FETCH``): where the source lies
    beside the target, aligned, and the pair's distance stalls (its pushing face out of reach at
    the edge, or each press carrying the target along), the target is pushed along its own long
    axis to the source instead (the grouping predicate asks only for the pair's centres and yaws).
    After a swap of roles (``GroupingConfig.swap_stall_ticks``), "source" and "target" read the
    other way round."""

    _KEY: ClassVar[str] = "expert.grouping.fetch"
    _MAY_BE_ZERO: ClassVar[frozenset[str]] = frozenset({"max_fetches"})

    stall_ticks: int = 80
    stall_m: float = 0.005
    """A fetch is considered once the pair's centre distance has not fallen by ``stall_m`` in this
    many ticks (not before: on the scenes where the source's own push works, nothing changes)."""
    across_m: float = 0.07
    """... with the source at most this far from the target's long axis (a gap of about 3.5 cm
    between their long sides; the target is brought beside it, level with it)."""
    along_max_m: float = 0.12
    """... and at most this far along it (the target is not carried further)."""
    yaw_rad: float = math.radians(10.0)
    """... and their yaws (mod pi) within this."""
    done_m: float = 0.008
    """A fetch ends once the target is this close to the source's side ..."""
    ticks: int = 150
    """... or after this many ticks (it found no push that brings the target)."""
    max_fetches: int = 2
    """Fetches per episode, at most (0: none)."""
    sweep_gap_m: float = 0.003
    """The target's travel must stay this clear of the blocks other than the source."""


@dataclass(frozen=True)
class GroupingConfig(_Checked):
    """The grouping expert (:mod:`upp.sim.experts.grouping`): when it turns, transports, pursues and
    presses the block, and how; its ways in and repositioning pushes are nested."""

    _KEY: ClassVar[str] = "expert.grouping"
    _MAY_BE_ZERO: ClassVar[frozenset[str]] = frozenset(
        {"slot_shift_m", "near_side_probability", "turn_flips_max", "max_swaps"}
    )
    _AT_MOST_ONE: ClassVar[frozenset[str]] = frozenset({"near_side_probability", "axis_min_cos"})

    side_tie_m: float = 0.03
    """Route lengths to the two sides' staging points this close count as a tie: either side may
    be taken (varied demonstrations) ..."""
    near_side_probability: float = 0.7
    """... the side the block is on with this probability."""
    slot_shift_m: float = 0.008
    """Half range of the random shift of the slot along the target's long axis (varied goals)."""
    turn_enter_rad: float = math.radians(30.0)
    turn_leave_rad: float = math.radians(10.0)
    """A yaw error above ``turn_enter_rad`` starts a turn (pushing a long side with a lever arm, the
    block sliding sideways), one below ``turn_leave_rad`` ends it (hysteresis, no dithering);
    smaller errors are corrected on the way in."""
    turn_speed_m_s: float = 0.05
    """Pushing speed while turning."""
    turn_progress_m_per_rad: float = 0.05
    """Progress (m) per radian of yaw error still to correct: a turn counts as progress towards
    the goal (stall detection), while turning and on the way in."""
    turn_room_m: float = 0.08
    turn_room_start_m: float = 0.02
    turn_room_samples: int = 4
    turn_room_gap_m: float = 0.005
    """A block is turned towards a side (sliding that way) only with room there: its centre
    ``turn_room_m`` on inside the workspace and ``turn_room_samples`` poses from
    ``turn_room_start_m`` to ``turn_room_m`` on clear of other blocks by ``turn_room_gap_m``."""
    turn_edge_look_m: float = 0.03
    """A block being turned whose sideways slide would bring its centre within the approach's
    ``edge_margin_m`` of the workspace edge in this much more travel is turned from its other long
    side instead: turned on towards the edge, it would leave the EE no face to bring it back."""
    turn_again_m: float = 0.03
    """No turn begins within this of where one already began: the push that followed it (a
    transport steering round a neighbour, a pursuit) turned the block back, the turn slid it
    back, and the two took turns without progress; the yaw is then corrected on the way, and a
    turn is allowed again once the block has moved on."""
    turn_flips_max: int = 3
    """Switches of one turn to the other side, at most (where the other side proves unreachable, the
    turn is switched back): no endless flipping."""
    press_out_m: float = 0.06
    press_along_m: float = 0.02
    """Close to the slot (``press_out_m`` out, ``press_along_m`` off the line): press it in."""
    press_speed_m_s: float = 0.04
    """Pushing speed while pressing the block into the slot and while side-stepping: gentle, the
    target is close."""
    press_min_m: float = 0.005
    """A block at (or inside) its aimed distance from the slot is still pressed towards it this
    much: the corner against the target's side turns it flush."""
    lookahead_m: float = 0.05
    """How far ahead on the approach line the pursued point runs."""
    end_clear_m: float = 0.002
    """On an end approach, a block still turned from the target is pursued along a line moved out
    from the target's side by as much as its leading corner reaches past the gap, plus this: on
    the line itself, the corner catches the target's end and shoves the target ahead."""
    end_shift_max_m: float = 0.006
    """... by this much at most (a block turned further would be steered off the narrow funnel of
    its way in; such a turn is corrected against the target's side)."""
    side_step_m: float = 0.003
    side_step_look_m: float = 0.03
    """On an end approach, a block offset from its line towards the target by more than
    ``side_step_m``, its leading end within ``side_step_look_m`` of the target's end, is first
    pushed sideways onto the line: an end-on push steers too little, and its leading end would
    shove the target ahead of it along the line."""
    funnel_keep_m: float = 0.02
    """A block being pursued (or pressed) stays on its way in until it leaves the funnel by this much
    more: at the funnel's edge, pursuit and transport would take turns, each push given up a few
    ticks in, and the block stands still."""
    funnel_keep_ticks: int = 50
    """... for this many ticks at most (a block kept there that long found no push to bring it in)."""
    adopt_out_m: float = 0.07
    """A block off its own approach's way in but on another's, at most this far out from that one's
    slot with its lane clear (it slid round the target), takes that approach: carried on to the
    chosen slot, it would shove the target along."""
    staged_m: float = 0.015
    """A block this close to the staging point while its way in is still refused (a neighbour in the
    lane that the crowding check let pass) gives that way in up and takes another, instead of
    waiting there, its pusher flipping between faces."""
    switch_m: float = 0.03
    """In transport, aim at the next route point once the block's centre is this close to the current one."""
    route_speed_base_m_s: float = 0.02
    route_speed_gain_per_s: float = 0.5
    route_speed_min_m_s: float = 0.03
    """Transport and pursuit speed ``base + gain * distance still to go``, within
    [``route_speed_min_m_s``, ``push_speed_m_s``]: slower near the staging point and the slot."""
    axis_keep_rad: float = math.radians(70.0)
    """In transport the block is pushed along one of its own axes (yaw held), the one nearest the
    route, until the route turns this far from it: a direction off the axes makes the pusher flip
    between two faces, each push sliding the block along the face normal, not the route."""
    axis_min_cos: float = 0.25
    """An axis further than about 75 degrees from the route is never taken (pushing across the
    route, now one way, now the other, makes no progress where the useful axis is blocked)."""
    sweep_m: float = 0.03
    sweep_start_m: float = 0.01
    sweep_samples: int = 3
    sweep_gap_m: float = 0.003
    """In transport the block is not pushed along an axis that brings it within ``sweep_gap_m`` of
    another block in the next ``sweep_m`` (``sweep_samples`` poses checked from ``sweep_start_m``)."""
    swap_stall_ticks: int = 150
    max_swaps: int = 1
    """Once the pair's centre distance has not fallen by ``fetch.stall_m`` in this many ticks (and
    no fetch finished it), the blocks change roles: the target is brought to the source, by the
    same modes (the predicate asks only for the pair's centres and yaws). A source wedged at the
    edge or against a neighbour, whose every push fails, often leaves a target that is free to
    move. At most ``max_swaps`` times per episode (0: never)."""
    approach: ApproachConfig = field(default_factory=ApproachConfig)
    reposition: RepositionConfig = field(default_factory=RepositionConfig)
    fetch: FetchConfig = field(default_factory=FetchConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.turn_leave_rad > self.turn_enter_rad:
            raise ValueError(
                f"{self._KEY}.turn_leave_rad must not exceed turn_enter_rad (hysteresis), got "
                f"{self.turn_leave_rad!r} > {self.turn_enter_rad!r}"
            )


@dataclass(frozen=True)
class ExpertConfig(_Checked):
    """Tunable behaviour of the experts (SI units). Defaults give ~10 cm/s operator-like motion.

    The top-level fields are the shared push machine's (``PushingExpert``); the nested configs hold
    the other concerns (see the module docstring)."""

    _KEY: ClassVar[str] = "expert"
    _AT_MOST_ONE: ClassVar[frozenset[str]] = frozenset({"lever_deadband", "near_other_share"})

    max_speed_m_s: float = 0.10
    max_accel_m_s2: float = 0.40
    max_yaw_rate_rad_s: float = 1.2
    max_yaw_accel_rad_s2: float = 4.0
    """Bounds of the commanded EE motion (smooth, operator-like; see ``SmoothTracker``)."""
    push_speed_m_s: float = 0.07
    """Pushing speed, at most (the skills slow down near their goals)."""
    engage_speed_m_s: float = 0.05
    """Speed while moving onto the contact, retreating and pushing short recovery pushes."""
    standoff_m: float = 0.025
    """Pre-contact distance between the pads and the face before moving in."""
    transit_margin_m: float = 0.008
    """Extra clearance beyond the footprint's circle when travelling around blocks."""
    min_transit_clearance_m: float = 0.016
    """The transit clearance may shrink to this (EE point to block) near a cramped contact."""
    pad_clearance_m: float = 0.004
    """Smallest gap between the pads and a block that is not being pushed."""
    push_lead_m: float = 0.015
    """How far ahead of the contact the EE target runs while pushing."""
    side_max_angle_rad: float = math.radians(55.0)
    end_max_angle_rad: float = math.radians(30.0)
    """Largest angle between pushing straight into a long side (an end) and the intent's direction."""
    fallback_side_max_angle_rad: float = math.radians(100.0)
    fallback_end_max_angle_rad: float = math.radians(55.0)
    """When no face suits the push (the right one is blocked or out of reach), accept worse ones:
    pushing a side far off-centre turns the block until a better face comes round."""
    replan_angle_rad: float = math.radians(65.0)
    replan_end_angle_rad: float = math.radians(40.0)
    """Re-plan when the face has turned this far from the push (or ``replan_slack_rad`` past its
    planned angle); an end face cannot steer the block, so it is given up sooner."""
    end_face_weight: float = 0.3
    """Preference of an end face relative to a long side (broadside pushes are steadier)."""
    contact_jitter_m: float = 0.008
    """Std of the random shift of the first contact point along the face (varied contacts)."""
    path_jitter: float = 0.25
    """Relative random cost per path corner (either way round an obstacle when about equal)."""
    rotation_gain_m_per_rad: float = 0.05
    """Lever arm (contact offset from the face's middle) per radian of wanted turn."""
    lever_deadband: float = 0.8
    """Share of the contact's half width added to the lever arm (a flat contact resists turning)."""
    lever_ramp_rad: float = 0.1
    """... ramped in over this much wanted turn (no lever arm for a block already square)."""
    max_rotation_offset_m: float = 0.035
    """Largest lever arm: a contact further off the middle spins the block instead of pushing it."""
    contact_lost_m: float = 0.04
    """Re-plan when the EE is this far (beyond the standoff) from where the contact should be."""
    stall_ticks: int = 30
    stall_progress_m: float = 0.004
    """Re-plan when the skill's error has not fallen by this much in ``stall_ticks`` ticks."""
    diverge_m: float = 0.015
    """Give up a push once the skill's error has grown this much above its best (overshoot)."""
    retreat_m: float = 0.03
    """How far the EE backs off from the face before re-planning."""
    recovery_push_m: float = 0.04
    """When no contact suits the intent, push the block this far the most useful reachable way."""
    waypoint_switch_m: float = 0.012
    """Head for the next path corner once the EE is this close to the current one."""
    yaw_range_rad: float = math.radians(115.0)
    """Keep the wrist within this of its start yaw (a human operator does not spin the wrist)."""
    arrive_m: float = 0.008
    """The push begins once the EE is this close to the pre-contact pose."""
    retreat_done_m: float = 0.005
    """A retreat ends (a new approach begins) once the EE is this close to its backed-off point."""
    approach_moved_m: float = 0.01
    approach_turned_rad: float = 0.1
    """A block that moves (turns) this much while the EE travels to its contact gets a new contact
    plan: the planned contact and path no longer fit it."""
    replan_slack_rad: float = 0.17
    """A push is also given up once its face has turned this much (about 10 degrees) past the push
    angle it was planned at."""
    in_contact_m: float = 0.006
    """The push runs at the skill's speed only once the EE is this close to the contact pose;
    before, no faster than ``engage_speed_m_s`` (no impact on the face)."""
    near_other_share: float = 0.5
    """While pushing, pads nearer than this share of ``pad_clearance_m`` to another block end the
    push: they are about to catch it (unless the skill may touch others)."""
    contact: ContactConfig = field(default_factory=ContactConfig)
    edge_guard: EdgeGuardConfig = field(default_factory=EdgeGuardConfig)
    route: RouteConfig = field(default_factory=RouteConfig)
    displacement: DisplacementConfig = field(default_factory=DisplacementConfig)
    singulation: SingulationConfig = field(default_factory=SingulationConfig)
    grouping: GroupingConfig = field(default_factory=GroupingConfig)


@dataclass(frozen=True)
class PushIntent:
    """What a skill wants from the block this tick.

    ``direction``: unit (2,) world direction the block's centre should move; ``rotation_rad``: the
    signed turn still wanted, or None when the orientation is free (the block is then steered so
    that it travels along ``direction``); ``speed_m_s``: pushing speed; ``progress_m``: a
    scalar error that should fall while pushing (stall detection); ``sides_only``: push only on
    the long sides (the block then travels broadside, its long axis across the direction).
    """

    direction: np.ndarray
    speed_m_s: float
    progress_m: float
    rotation_rad: float | None = None
    sides_only: bool = False


class Phase(StrEnum):
    """The shared push machine's phases (``PushingExpert``): travel to a pre-contact pose, push,
    back off (after a stall, a bad contact or a guard) and approach again."""

    APPROACH = "approach"
    PUSH = "push"
    RETREAT = "retreat"


class GroupingMode(StrEnum):
    """What the grouping expert is doing with the source block (``GroupingExpert``)."""

    UNDECIDED = "undecided"  # chosen afresh on the next tick
    TURN = "turn"  # aligning the block's yaw with the target's
    PRESS = "press"  # the last centimetres against the target
    PURSUE = "pursue"  # the block is on its way in: follow it
    REPOSITION = "reposition"  # a push that frees a block stuck at the edge
    TRANSPORT = "transport"  # along a planned route to the staging point
    FETCH = "fetch"  # the target pushed the last centimetres to the source
