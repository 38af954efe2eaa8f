"""Contacts on a block's faces: where the pads touch, where the EE must be, and which contacts suit
a desired push.

Faces are numbered in the block frame by their outward normals: 0 = +x and 2 = -x (the short
ends), 1 = +y and 3 = -y (the long sides). A contact's ``offset_m`` is its position along the face,
measured on the face's tangent ``t = perp(n)`` from the face's midpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upp.sim.experts.pusher import PusherFootprint
from upp.sim.geometry import Box, cross2, perp

FACE_NORMALS_LOCAL = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
SIDE_FACES: tuple[int, ...] = (1, 3)
END_FACES: tuple[int, ...] = (0, 2)


@dataclass(frozen=True)
class Contact:
    """A point on face ``face`` of the block at ``offset_m`` along the face's tangent."""

    face: int
    offset_m: float

    def __post_init__(self) -> None:
        if self.face not in (0, 1, 2, 3):
            raise ValueError(f"Contact.face must be 0..3, got {self.face!r}")
        if not math.isfinite(self.offset_m):
            raise ValueError(f"Contact.offset_m must be finite, got {self.offset_m!r}")


def face_normal(box: Box, face: int) -> np.ndarray:
    """Outward unit normal of ``face`` in the world frame (2,)."""
    return FACE_NORMALS_LOCAL[face] @ box.axes


def face_tangent(box: Box, face: int) -> np.ndarray:
    """Unit tangent of ``face`` in the world frame (2,): the normal turned by +90 degrees."""
    return perp(face_normal(box, face))


def face_half_length(box: Box, face: int) -> float:
    """Half the length of ``face`` (m): the block's half length for a side, half width for an end."""
    return box.half_length_m if face in SIDE_FACES else box.half_width_m


def face_depth(box: Box, face: int) -> float:
    """Distance (m) from the block's centre to ``face``'s plane."""
    return box.half_width_m if face in SIDE_FACES else box.half_length_m


def contact_point(box: Box, contact: Contact) -> np.ndarray:
    """World point (2,) of ``contact`` on the block's boundary."""
    n = face_normal(box, contact.face)
    return box.center + n * face_depth(box, contact.face) + face_tangent(box, contact.face) * contact.offset_m


def push_angle(box: Box, face: int, direction: np.ndarray) -> float:
    """Angle (rad, in [0, pi]) between pushing straight into ``face`` (-n) and ``direction``."""
    c = float(np.clip(-face_normal(box, face) @ direction, -1.0, 1.0))
    return math.acos(c)


def centre_line_offset(box: Box, face: int, direction: np.ndarray) -> float:
    """Offset on ``face`` where the line through the block's centre along ``direction`` enters it
    (pushing there drives the centre along ``direction`` without a lever arm). Unbounded when the
    direction runs parallel to the face; callers clip it."""
    n = face_normal(box, face)
    along = -float(n @ direction)  # > 0 when the push goes into the face
    if along < 1e-6:
        return math.copysign(math.inf, float(face_tangent(box, face) @ -direction) or 1.0)
    t = face_depth(box, face) / along  # the line x = centre - t d meets the face plane
    return float(face_tangent(box, face) @ (-t * direction))


def torque_per_offset(box: Box, face: int, direction: np.ndarray) -> float:
    """d(torque about the centre)/d(offset) for a push along ``direction`` on ``face``: its sign says
    which way moving the contact along the face turns the block (positive = counter-clockwise)."""
    return cross2(face_tangent(box, face), direction)


def contact_half_width(face: int, pusher: PusherFootprint) -> float:
    """Half the width (m) of the pads' contact on ``face``: both pads side by side on a long side
    (``half_span_m``); one finger's narrow face on an end (``pad_half_m[0]``), which is narrower
    than the block, so a push on the end of a block in a stack does not catch its neighbours."""
    return pusher.pad_half_m[0] if face in END_FACES else pusher.half_span_m


def max_offset(
    box: Box, face: int, pusher: PusherFootprint, edge_margin_m: float, min_offset_m: float
) -> float:
    """Largest |offset| (m) keeping the contact's centre line ``edge_margin_m`` inside the face's
    ends, and at least ``min_offset_m`` (a face about as narrow as the contact: a small slack
    around the middle). The expert's values are ``ContactConfig.face_end_margin_m`` and
    ``min_offset_range_m`` (see ``ContactPlanning._max_offset``)."""
    return max(
        face_half_length(box, face) - edge_margin_m - 0.5 * contact_half_width(face, pusher), min_offset_m
    )


def ee_pose_at(
    box: Box, contact: Contact, pusher: PusherFootprint, standoff_m: float = 0.0
) -> tuple[np.ndarray, float]:
    """EE ``(xy (2,), yaw)`` with the pads flat on ``contact`` (``standoff_m`` back along the
    normal). On a long side the EE's x axis points into the face (both pads touch); on an end its
    y axis does (the leading finger touches). The jaw is symmetric under a half turn, so callers
    may add pi to the yaw (see :func:`closest_equivalent_yaw`)."""
    n = face_normal(box, contact.face)
    push_yaw = math.atan2(-n[1], -n[0])
    if contact.face in END_FACES:
        return contact_point(box, contact) + n * (pusher.half_span_m + standoff_m), push_yaw - math.pi / 2
    return contact_point(box, contact) + n * (pusher.front_m + standoff_m), push_yaw


def closest_equivalent_yaw(yaw_rad: float, reference_rad: float) -> float:
    """``yaw_rad`` or ``yaw_rad + pi`` (the jaw looks the same), whichever is closer to the reference."""
    best = yaw_rad + math.pi * round((reference_rad - yaw_rad) / math.pi)
    return float(best)
