"""The cleaning scenes: four cuboids on the table (the paper's fourth experiment), sampled per seed.

Built on :class:`upp.sim.scenes.SceneSampler` (the same checks: in the workspace, wholly visible,
clear of the gripper's start, footprints apart by ``min_gap_m``). To make grouping worth a push,
the objects come in two pairs: with probability ``near_pair_p`` a pair's second object lies
``pair_distance_m`` from the first, roughly beside it (within 40 degrees of its short axis), its
yaw within ``pair_yaw_rad`` of the first's; otherwise it is placed anywhere. The episode's task is
a placeholder (PushEnv needs one); Group sets the real prompt.
"""

from __future__ import annotations

import math

import numpy as np

from upp.sim.config import EnvConfig
from upp.sim.scenes import SceneSampler, SceneSetting
from upp.sim.spec import ObjectSpec, SceneSpec, TaskSpec

CLEANING = "cleaning"
"""The preset name (the seed stream's entropy includes it)."""


class CleaningSampler(SceneSampler):
    """Four objects in two (often near, similarly aligned) pairs; see the module docstring."""

    def __init__(
        self,
        env: EnvConfig | None = None,
        split: str = "eval",
        n_objects: int = 4,
        near_pair_p: float = 0.75,
        pair_distance_m: tuple[float, float] = (0.06, 0.14),
        pair_yaw_rad: float = math.radians(35.0),
    ) -> None:
        if not 2 <= n_objects <= 6:
            raise ValueError(f"a cleaning scene has 2 to 6 objects, got n_objects={n_objects}")
        if not 0.0 <= near_pair_p <= 1.0:
            raise ValueError(f"near_pair_p must be in [0, 1], got {near_pair_p}")
        super().__init__(SceneSetting("grouping", (n_objects, n_objects)), env, split, CLEANING)
        self.n_objects, self.near_pair_p = n_objects, near_pair_p
        self.pair_distance_m, self.pair_yaw_rad = tuple(pair_distance_m), float(pair_yaw_rad)

    def _near(self, rng: np.random.Generator, first: ObjectSpec) -> ObjectSpec:
        d = rng.uniform(*self.pair_distance_m)
        side = first.theta_rad + math.pi / 2 + rng.uniform(-math.radians(40), math.radians(40))
        side += math.pi * int(rng.integers(2))
        obj = self.setting.objects.draw(
            rng,
            first.x_m + d * math.cos(side),
            first.y_m + d * math.sin(side),
            first.theta_rad + rng.uniform(-self.pair_yaw_rad, self.pair_yaw_rad),
        )
        return obj

    def _try(self, rng: np.random.Generator, seed: int) -> SceneSpec | None:
        ee_xy, ee_yaw = self._ee_start(rng)
        keepout = self._gripper_keepout(ee_xy, ee_yaw)
        placed: list[ObjectSpec] = []
        while len(placed) < self.n_objects:
            first = self._place_loose(rng, placed, keepout)
            if first is None:
                return None
            placed.append(first)
            if len(placed) == self.n_objects:
                break
            second = None
            if rng.random() < self.near_pair_p:
                for _ in range(50):
                    cand = self._near(rng, first)
                    if self._admissible([cand], placed, self.setting.min_gap_m, keepout):
                        second = cand
                        break
            second = second or self._place_loose(rng, placed, keepout)
            if second is None:
                return None
            placed.append(second)
        task = TaskSpec("grouping", 0, target_index=1)
        return SceneSpec(tuple(placed), task, tuple(ee_xy), ee_yaw, seed=int(seed), setting=CLEANING)
