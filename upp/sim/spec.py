"""Scene and task descriptions: what a scene sampler produces and ``PushEnv.reset`` consumes.

A ``SceneSpec`` is plain data (no MuJoCo objects), so scenes can be stored with a dataset,
compared for determinism and sent to worker processes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from upp.prompt import task_index
from upp.validate import as_float_tuple, check_positive

BLOCK_SIZE_M: tuple[float, float, float] = (0.12, 0.03, 0.03)
"""The paper's training blocks: 120 x 30 x 30 mm (length along the object's local x)."""
UNSEEN_BLOCK_SIZE_M: tuple[float, float, float] = (0.115, 0.034, 0.034)
"""The paper's unseen-object set: 115 x 34 x 34 mm."""
BLOCK_RGBA: tuple[float, float, float, float] = (0.80, 0.12, 0.10, 1.0)
"""Red, as the blocks used for data collection in the paper."""


@dataclass(frozen=True)
class ObjectSpec:
    """One rigid cuboid resting on the table: planar pose, full size (length, width, height) in m,
    mass and sliding friction coefficient (MuJoCo takes the larger coefficient of two touching
    geoms; the table's is lower than any object's, so this value governs the object's contacts)."""

    x_m: float
    y_m: float
    theta_rad: float
    size_m: tuple[float, float, float] = BLOCK_SIZE_M
    mass_kg: float = 0.08
    friction: float = 0.5
    rgba: tuple[float, float, float, float] = BLOCK_RGBA

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "theta_rad"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"ObjectSpec.{name} must be finite, got {value!r}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "size_m", as_float_tuple("ObjectSpec.size_m", self.size_m, 3))
        object.__setattr__(self, "rgba", as_float_tuple("ObjectSpec.rgba", self.rgba, 4))
        if min(self.size_m) <= 0.0:
            raise ValueError(f"ObjectSpec.size_m must be positive, got {self.size_m!r}")
        check_positive(self, "mass_kg", "friction")

    @property
    def pose(self) -> np.ndarray:
        """(3,) [x_m, y_m, theta_rad]."""
        return np.array([self.x_m, self.y_m, self.theta_rad])

    @property
    def footprint_radius_m(self) -> float:
        """Radius of the circle around the footprint (half the footprint diagonal)."""
        return 0.5 * math.hypot(self.size_m[0], self.size_m[1])


@dataclass(frozen=True)
class TaskSpec:
    """A task in true-state terms: the task name, the source object and what the goal is.

    displacement: ``goal_xy_m`` (2,) the table point the source should reach.
    grouping:     ``target_index`` the object the source should be grouped with.
    singulation:  ``direction_xy`` (2,) unit push direction in the table plane, away from the cluster.

    A scene sampler produces the intended task; ``PushEnv`` resolves the episode's task from the
    prompt with the oracles (``upp.sim.prompts.resolve_prompt``), and success is judged on that one.
    """

    task: str
    source_index: int
    target_index: int | None = None
    goal_xy_m: tuple[float, float] | None = None
    direction_xy: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        task_index(self.task)
        if int(self.source_index) != self.source_index or self.source_index < 0:
            raise ValueError(f"TaskSpec.source_index must be a non-negative int, got {self.source_index!r}")
        object.__setattr__(self, "source_index", int(self.source_index))
        required = {"displacement": "goal_xy_m", "grouping": "target_index", "singulation": "direction_xy"}[
            self.task
        ]
        for name in ("target_index", "goal_xy_m", "direction_xy"):
            present = getattr(self, name) is not None
            if present != (name == required):
                raise ValueError(
                    f"a {self.task} TaskSpec needs {required} and only it, got "
                    f"target_index={self.target_index!r}, goal_xy_m={self.goal_xy_m!r}, direction_xy={self.direction_xy!r}"
                )
        if self.goal_xy_m is not None:
            object.__setattr__(self, "goal_xy_m", as_float_tuple("TaskSpec.goal_xy_m", self.goal_xy_m, 2))
        if self.target_index is not None:
            if int(self.target_index) != self.target_index or self.target_index < 0:
                raise ValueError(
                    f"TaskSpec.target_index must be a non-negative int, got {self.target_index!r}"
                )
            if self.target_index == self.source_index:
                raise ValueError(
                    f"grouping needs two distinct objects, got source = target = {self.source_index}"
                )
            object.__setattr__(self, "target_index", int(self.target_index))
        if self.direction_xy is not None:
            d = np.array(as_float_tuple("TaskSpec.direction_xy", self.direction_xy, 2))
            n = float(np.linalg.norm(d))
            if n < 1e-9:
                raise ValueError(f"TaskSpec.direction_xy must be non-zero, got {self.direction_xy!r}")
            object.__setattr__(self, "direction_xy", (float(d[0] / n), float(d[1] / n)))

    def check_objects(self, n_objects: int) -> None:
        """Raise if an object index is out of range for a scene of ``n_objects``."""
        for name in ("source_index", "target_index"):
            idx = getattr(self, name)
            if idx is not None and not 0 <= idx < n_objects:
                raise ValueError(f"TaskSpec.{name}={idx} is out of range for a scene of {n_objects} objects")


@dataclass(frozen=True)
class SceneSpec:
    """An episode's initial state: objects, the intended task, and where the gripper starts.

    ``seed`` and ``setting`` record where a sampled scene came from (preset name and seed) so an
    episode can be regenerated; they play no part in the physics.
    """

    objects: tuple[ObjectSpec, ...]
    task: TaskSpec
    ee_start_xy_m: tuple[float, float] = (0.20, 0.0)
    ee_start_yaw_rad: float = 0.0
    seed: int | None = None
    setting: str = ""

    def __post_init__(self) -> None:
        objects = tuple(self.objects)
        if not objects:
            raise ValueError("a scene needs at least one object")
        if not all(isinstance(o, ObjectSpec) for o in objects):
            raise ValueError(
                f"SceneSpec.objects must be ObjectSpec instances, got {[type(o).__name__ for o in objects]}"
            )
        object.__setattr__(self, "objects", objects)
        object.__setattr__(
            self, "ee_start_xy_m", as_float_tuple("SceneSpec.ee_start_xy_m", self.ee_start_xy_m, 2)
        )
        if not math.isfinite(float(self.ee_start_yaw_rad)):
            raise ValueError(f"SceneSpec.ee_start_yaw_rad must be finite, got {self.ee_start_yaw_rad!r}")
        self.task.check_objects(len(objects))
        if self.task.task == "grouping" and len(objects) < 2:
            raise ValueError("grouping needs at least two objects")

    @property
    def n_objects(self) -> int:
        return len(self.objects)

    def poses(self) -> np.ndarray:
        """(N, 3) initial [x_m, y_m, theta_rad] of the objects."""
        return np.stack([o.pose for o in self.objects])
