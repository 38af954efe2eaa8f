"""The gripper's footprint at pushing height, as the experts see it.

The simulator's gripper (``upp.sim.config.GripperConfig``) holds two box fingers at a fixed
opening: in the EE frame each pad is ``finger_width_m`` along x and ``finger_thickness_m`` along
y, the pads sitting either side of the EE point across a gap of ``finger_gap_m``. The experts push
with the pads' +x (or -x) faces, both pads on the object's face, so the EE's x axis points along
the push and the contact is a line ``span_m`` wide; the EE point then sits ``finger_width_m / 2``
behind the contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upp.sim.config import GripperConfig
from upp.sim.geometry import Box, box_gap


@dataclass(frozen=True)
class PusherFootprint:
    """Two pads of half extents ``pad_half_m`` (x, y) centred at EE-frame y = +-``pad_offset_y_m``."""

    pad_half_m: tuple[float, float]
    pad_offset_y_m: float

    @classmethod
    def from_gripper(cls, gripper: GripperConfig) -> PusherFootprint:
        return cls(
            pad_half_m=(0.5 * gripper.finger_width_m, 0.5 * gripper.finger_thickness_m),
            pad_offset_y_m=0.5 * (gripper.finger_gap_m + gripper.finger_thickness_m),
        )

    @property
    def front_m(self) -> float:
        """Distance from the EE point to the pads' pushing faces along EE x (m)."""
        return self.pad_half_m[0]

    @property
    def half_span_m(self) -> float:
        """Half the outer width of the jaw across the opening axis (m)."""
        return self.pad_offset_y_m + self.pad_half_m[1]

    @property
    def radius_m(self) -> float:
        """Radius of the circle around the whole footprint (m), for yaw-free path planning."""
        return math.hypot(self.front_m, self.half_span_m)

    def pads(self, ee_xy_m: np.ndarray, ee_yaw_rad: float) -> list[Box]:
        """The two pads as world-frame boxes."""
        c, s = math.cos(ee_yaw_rad), math.sin(ee_yaw_rad)
        y_axis = np.array([-s, c])
        return [
            Box(*(np.asarray(ee_xy_m) + sign * self.pad_offset_y_m * y_axis), ee_yaw_rad, *self.pad_half_m)
            for sign in (1.0, -1.0)
        ]

    def clearance(self, ee_xy_m: np.ndarray, ee_yaw_rad: float, obstacles: list[Box]) -> float:
        """Smallest gap (m) between the pads and any obstacle; inf without obstacles, 0 on contact."""
        pads = self.pads(ee_xy_m, ee_yaw_rad)
        return min((box_gap(p, o) for p in pads for o in obstacles), default=math.inf)
