"""Settings of the experts and the per-tick request a skill makes of the shared push machine."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np


@dataclass(frozen=True)
class ExpertConfig:
    """Tunable behaviour of the experts (SI units). Defaults give ~10 cm/s operator-like motion."""

    max_speed_m_s: float = 0.10
    max_accel_m_s2: float = 0.40
    max_yaw_rate_rad_s: float = 1.2
    max_yaw_accel_rad_s2: float = 4.0
    push_speed_m_s: float = 0.07
    engage_speed_m_s: float = 0.05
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
    fallback_side_max_angle_rad: float = math.radians(100.0)
    fallback_end_max_angle_rad: float = math.radians(55.0)
    """When no face suits the push (the right one is blocked or out of reach), accept worse ones:
    pushing a side far off-centre turns the block until a better face comes round."""
    replan_angle_rad: float = math.radians(65.0)
    replan_end_angle_rad: float = math.radians(40.0)
    """Re-plan when the face has turned this far from the push (or 10 deg past its planned angle);
    an end face cannot steer the block, so it is given up sooner."""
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
    max_rotation_offset_m: float = 0.035
    contact_lost_m: float = 0.04
    """Re-plan when the EE is this far (beyond the standoff) from where the contact should be."""
    stall_ticks: int = 30
    stall_progress_m: float = 0.004
    """Re-plan when the skill's error has not fallen by this much in ``stall_ticks`` ticks."""
    diverge_m: float = 0.015
    """Give up a push once the skill's error has grown this much above its best (overshoot)."""
    retreat_m: float = 0.03
    recovery_push_m: float = 0.04
    """When no contact suits the intent, push the block this far the most useful reachable way."""
    waypoint_switch_m: float = 0.012
    """Head for the next path corner once the EE is this close to the current one."""
    yaw_range_rad: float = math.radians(115.0)
    """Keep the wrist within this of its start yaw (a human operator does not spin the wrist)."""

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if isinstance(value, int | float) and not (math.isfinite(value) and value > 0):
                raise ValueError(f"ExpertConfig.{name} must be a positive number, got {value!r}")
        if self.lever_deadband > 1.0:
            raise ValueError(f"ExpertConfig.lever_deadband must be in (0, 1], got {self.lever_deadband!r}")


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

    UNDECIDED = ""  # chosen afresh on the next tick
    TURN = "turn"  # aligning the block's yaw with the target's
    PRESS = "press"  # the last centimetres against the target
    PURSUE = "pursue"  # the block is on its way in: follow it
    REPOSITION = "reposition"  # a push that frees a block stuck at the edge
    TRANSPORT = "transport"  # along a planned route to the target's end
