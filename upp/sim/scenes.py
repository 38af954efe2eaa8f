"""Scene samplers for the paper's settings, each reproducible from an integer seed.

Every scene satisfies, by rejection sampling:
- objects lie in the workspace, wholly visible in the table image (all 8 box corners inside it,
  clear of the gripper's image region) and clear of the gripper's start;
- footprints do not overlap: loose objects keep ``min_gap_m``; a cluster's members touch or nearly
  touch (gaps of ``cluster_gap_m``) and clusters keep ``cluster_separation_m`` from everything else;
- goals are reachable and clear: a displacement goal lies in the workspace shrunk by
  ``reach_margin_m``, inside the image, ``goal_distance_m`` from the source and with room for the
  source there; a singulation push leads to such a point as well.

Seeds: the SeedSequence entropy is (split, preset name, seed), so the ``"eval"`` split never
reproduces a ``"train"`` scene for any seed, and two presets with the same seed are independent.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from upp.camera import world_camera
from upp.prompt import TASKS
from upp.sim.config import EnvConfig
from upp.sim.geometry import polygon_separation, rect_corners
from upp.sim.spec import BLOCK_RGBA, BLOCK_SIZE_M, UNSEEN_BLOCK_SIZE_M, ObjectSpec, SceneSpec, TaskSpec
from upp.validate import as_float_tuple, check_range

SPLITS: dict[str, int] = {"train": 0, "eval": 1}
"""Seed-stream code of each split (the first SeedSequence entropy word)."""

_SCENE_TRIES = 200
_PLACE_TRIES = 200
_IMAGE_MARGIN_PX = 3.0
_WRIST_TOP_M = 0.25
"""Top of the gripper's visual parts above the EE point, for the occlusion check."""

Keepout = tuple[np.ndarray, np.ndarray]
"""The gripper's start footprint (4, 2) and its image bounding box [u0, v0, u1, v1]."""
Rng = np.random.Generator


@dataclass(frozen=True)
class ObjectDistribution:
    """Per-object randomization: fixed size with optional uniform jitter, uniform mass and friction.

    Mass 60-130 g spans printed blocks from sparse infill to solid PLA (134 g). Friction 0.3-0.55
    (PLA on wood or laminate): pushed at fingertip height a 30 mm block nears its tipping limit at
    about 0.8 and visibly hops from 0.7 at 10-20 cm/s, which real blocks do not do. The lower bound
    equals the gripper's coefficient, so the object's own value governs its contacts (MuJoCo takes
    the larger of the two).
    """

    size_m: tuple[float, float, float] = BLOCK_SIZE_M
    size_jitter_m: float = 0.0
    mass_kg: tuple[float, float] = (0.06, 0.13)
    friction: tuple[float, float] = (0.3, 0.55)
    rgba: tuple[float, float, float, float] = BLOCK_RGBA

    def __post_init__(self) -> None:
        object.__setattr__(self, "size_m", as_float_tuple("ObjectDistribution.size_m", self.size_m, 3))
        object.__setattr__(self, "rgba", as_float_tuple("ObjectDistribution.rgba", self.rgba, 4))
        for name in ("mass_kg", "friction"):
            value = as_float_tuple(f"ObjectDistribution.{name}", getattr(self, name), 2)
            if not 0.0 < value[0] <= value[1]:
                raise ValueError(f"ObjectDistribution.{name} must be 0 < low <= high, got {value!r}")
            object.__setattr__(self, name, value)
        if not 0.0 <= self.size_jitter_m < min(self.size_m) / 2:
            raise ValueError(
                f"ObjectDistribution.size_jitter_m must be in [0, min(size)/2), got {self.size_jitter_m!r}"
            )

    def draw(self, rng: np.random.Generator, x_m: float, y_m: float, theta_rad: float) -> ObjectSpec:
        size = np.array(self.size_m) + rng.uniform(-self.size_jitter_m, self.size_jitter_m, 3)
        return ObjectSpec(
            x_m,
            y_m,
            theta_rad,
            size_m=tuple(size),
            mass_kg=float(rng.uniform(*self.mass_kg)),
            friction=float(rng.uniform(*self.friction)),
            rgba=self.rgba,
        )


@dataclass(frozen=True)
class SceneSetting:
    """One scene distribution. ``n_objects``: inclusive range of loose objects (for singulation,
    besides the clusters); ``n_clusters`` clusters of ``cluster_size`` touching parallel objects."""

    task: str
    n_objects: tuple[int, int]
    n_clusters: int = 0
    cluster_size: int = 3
    objects: ObjectDistribution = field(default_factory=ObjectDistribution)
    min_gap_m: float = 0.02
    cluster_gap_m: tuple[float, float] = (0.0005, 0.004)
    cluster_separation_m: float = 0.06
    goal_distance_m: tuple[float, float] = (0.08, 0.22)
    group_distance_m: tuple[float, float] = (0.10, 0.28)
    singulation_push_m: float = 0.12
    reach_margin_m: float = 0.03
    gripper_clearance_m: float = 0.03

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"SceneSetting.task must be one of {list(TASKS)}, got {self.task!r}")
        lo, hi = (int(v) for v in self.n_objects)
        object.__setattr__(self, "n_objects", (lo, hi))
        if not 0 <= lo <= hi:
            raise ValueError(f"SceneSetting.n_objects must be 0 <= low <= high, got {self.n_objects!r}")
        if self.task == "singulation" and self.n_clusters < 1:
            raise ValueError("a singulation setting needs at least one cluster")
        if self.task != "singulation" and self.n_clusters:
            raise ValueError(
                f"clusters are only sampled for singulation, got n_clusters={self.n_clusters} for {self.task}"
            )
        needed = {"displacement": 1, "grouping": 2, "singulation": 0}[self.task]
        if lo < needed:
            raise ValueError(
                f"{self.task} needs at least {needed} loose objects, got n_objects={self.n_objects!r}"
            )
        for name in ("cluster_gap_m", "goal_distance_m", "group_distance_m"):
            value = as_float_tuple(f"SceneSetting.{name}", getattr(self, name), 2)
            check_range(f"SceneSetting.{name}", value)
            object.__setattr__(self, name, value)


def box_corners(obj: ObjectSpec) -> np.ndarray:
    """The 8 corners (8, 3) of an object's box resting on the table."""
    foot = rect_corners(obj.x_m, obj.y_m, obj.theta_rad, obj.size_m[0], obj.size_m[1])
    return np.concatenate(
        [np.column_stack([foot, np.zeros(4)]), np.column_stack([foot, np.full(4, obj.size_m[2])])]
    )


def footprint(obj: ObjectSpec) -> np.ndarray:
    """Footprint corners (4, 2) of an object."""
    return rect_corners(obj.x_m, obj.y_m, obj.theta_rad, obj.size_m[0], obj.size_m[1])


class SceneSampler:
    """Samples ``SceneSpec`` s of one ``SceneSetting`` for the geometry of an ``EnvConfig``."""

    def __init__(
        self, setting: SceneSetting, env: EnvConfig | None = None, split: str = "train", name: str = ""
    ) -> None:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
        self.setting = setting
        self.env = env or EnvConfig()
        self.split = split
        self.name = name or f"custom/{setting.task}"
        self.camera = world_camera(self.env.table_camera, self.env.image_width_px, self.env.image_height_px)

    # ----------------------------------------------------------------------------------- public
    def rng(self, seed: int) -> np.random.Generator:
        """The generator of scene ``seed``: entropy (split, preset name, seed)."""
        if int(seed) != seed or seed < 0:
            raise ValueError(f"scene seed must be a non-negative int, got {seed!r}")
        return np.random.default_rng(
            np.random.SeedSequence([SPLITS[self.split], zlib.crc32(self.name.encode()), int(seed)])
        )

    def sample(self, seed: int) -> SceneSpec:
        """The scene of ``seed`` (the same seed always gives the same scene)."""
        rng = self.rng(seed)
        for _ in range(_SCENE_TRIES):
            scene = self._try(rng, seed)
            if scene is not None:
                return scene
        raise RuntimeError(
            f"could not sample a valid {self.name} scene for seed {seed} in {_SCENE_TRIES} tries"
        )

    # ---------------------------------------------------------------------------------- helpers
    def _ee_start(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        x0 = self.env.workspace_x_m[0]
        xy = np.array([rng.uniform(x0 + 0.01, x0 + 0.04), rng.uniform(-0.06, 0.06)])
        return xy, float(rng.uniform(-0.15, 0.15))

    def _gripper_keepout(self, ee_xy: np.ndarray, ee_yaw: float) -> Keepout:
        """The gripper's footprint (4, 2) and its image-space bounding box [u0, v0, u1, v1]."""
        g = self.env.gripper
        foot = rect_corners(ee_xy[0], ee_xy[1], ee_yaw, g.palm_size_m[0], g.palm_size_m[1])
        pts = np.concatenate(
            [
                np.column_stack([foot, np.full(4, self.env.ee_height_m)]),
                np.column_stack([foot, np.full(4, _WRIST_TOP_M)]),
            ]
        )
        uv = self.camera.project(pts)
        return foot, np.concatenate([uv.min(0), uv.max(0)])

    def _visible(self, obj: ObjectSpec, gripper_box_px: np.ndarray) -> bool:
        uv = self.camera.project(box_corners(obj))
        w, h = self.camera.image_size
        m = _IMAGE_MARGIN_PX
        if uv.min() < m or uv[:, 0].max() > w - m or uv[:, 1].max() > h - m:
            return False
        lo, hi = uv.min(0), uv.max(0)
        return bool(
            hi[0] < gripper_box_px[0]
            or lo[0] > gripper_box_px[2]
            or hi[1] < gripper_box_px[1]
            or lo[1] > gripper_box_px[3]
        )

    def _in_workspace(self, corners: np.ndarray, margin_m: float = 0.0) -> bool:
        (x0, x1), (y0, y1) = self.env.workspace_x_m, self.env.workspace_y_m
        return bool(
            corners[:, 0].min() >= x0 + margin_m
            and corners[:, 0].max() <= x1 - margin_m
            and corners[:, 1].min() >= y0 + margin_m
            and corners[:, 1].max() <= y1 - margin_m
        )

    def _admissible(
        self,
        group: list[ObjectSpec],
        placed: list[ObjectSpec],
        gap_m: float,
        keepout: Keepout,
    ) -> bool:
        """A new group of objects fits: in the workspace, visible, clear of the gripper and of ``placed``."""
        foot_g, box_px = keepout
        for obj in group:
            foot = footprint(obj)
            if not self._in_workspace(foot) or not self._visible(obj, box_px):
                return False
            if polygon_separation(foot, foot_g) < self.setting.gripper_clearance_m:
                return False
            if any(polygon_separation(foot, footprint(p)) < gap_m for p in placed):
                return False
        return True

    def _random_pose(self, rng: np.random.Generator, margin_m: float) -> tuple[float, float, float]:
        (x0, x1), (y0, y1) = self.env.workspace_x_m, self.env.workspace_y_m
        return (
            float(rng.uniform(x0 + margin_m, x1 - margin_m)),
            float(rng.uniform(y0 + margin_m, y1 - margin_m)),
            float(rng.uniform(-math.pi, math.pi)),
        )

    def _place_loose(self, rng: Rng, placed: list[ObjectSpec], keepout: Keepout) -> ObjectSpec | None:
        dist = self.setting.objects
        margin = 0.5 * min(dist.size_m[:2])
        for _ in range(_PLACE_TRIES):
            obj = dist.draw(rng, *self._random_pose(rng, margin))
            if self._admissible([obj], placed, self.setting.min_gap_m, keepout):
                return obj
        return None

    def _place_cluster(self, rng: Rng, placed: list[ObjectSpec], keepout: Keepout) -> list[ObjectSpec] | None:
        """``cluster_size`` parallel objects side by side, touching or nearly touching, staggered
        along their long axes and slightly splayed."""
        s = self.setting
        dist = s.objects
        for _ in range(_PLACE_TRIES):
            cx, cy, phi = self._random_pose(rng, 0.08)
            along = np.array([math.cos(phi), math.sin(phi)])
            across = np.array([-along[1], along[0]])
            members: list[ObjectSpec] = []
            offset = 0.0
            for k in range(s.cluster_size):
                obj = dist.draw(rng, 0.0, 0.0, 0.0)
                if k:
                    offset += 0.5 * (members[-1].size_m[1] + obj.size_m[1]) + rng.uniform(*s.cluster_gap_m)
                stagger = rng.uniform(-0.25, 0.25) * obj.size_m[0]
                centre = np.array([cx, cy]) + across * offset + along * stagger
                members.append(replace(obj, x_m=float(centre[0]), y_m=float(centre[1]), theta_rad=phi))
            shift = across * offset / 2  # centre the cluster on (cx, cy)
            members = [replace(m, x_m=m.x_m - shift[0], y_m=m.y_m - shift[1]) for m in members]
            members = self._splay(rng, members)
            if members is not None and self._admissible(members, placed, s.cluster_separation_m, keepout):
                return members
        return None

    def _splay(self, rng: Rng, members: list[ObjectSpec]) -> list[ObjectSpec] | None:
        """Rotate members by a few degrees each while they stay apart (gap at least 0.3 mm)."""
        out: list[ObjectSpec] = []
        for m in members:
            for _ in range(10):
                cand = replace(m, theta_rad=float(m.theta_rad + rng.uniform(-0.12, 0.12)))
                if all(polygon_separation(footprint(cand), footprint(o)) >= 3e-4 for o in out):
                    out.append(cand)
                    break
            else:
                if all(polygon_separation(footprint(m), footprint(o)) >= 3e-4 for o in out):
                    out.append(m)
                else:
                    return None
        return out

    def _goal_ok(self, obj: ObjectSpec, goal_xy: np.ndarray, others: list[ObjectSpec]) -> bool:
        """The source fits at ``goal_xy`` (any yaw), the goal is reachable and in the image."""
        r = obj.footprint_radius_m
        box = np.array([[goal_xy[0] - r, goal_xy[1] - r], [goal_xy[0] + r, goal_xy[1] + r]])
        if not self._in_workspace(np.array([goal_xy]), self.setting.reach_margin_m):
            return False
        if not self._in_workspace(box, -r + 0.5 * obj.size_m[1]):
            return False
        uv = self.camera.project(np.array([goal_xy[0], goal_xy[1], 0.0]))
        w, h = self.camera.image_size
        if not (8 <= uv[0] <= w - 8 and 8 <= uv[1] <= h - 8):
            return False
        disc = rect_corners(goal_xy[0], goal_xy[1], 0.0, 2 * r, 2 * r)
        return all(polygon_separation(disc, footprint(o)) >= 0.01 for o in others)

    # ------------------------------------------------------------------------------ the sampling
    def _try(self, rng: np.random.Generator, seed: int) -> SceneSpec | None:
        s = self.setting
        ee_xy, ee_yaw = self._ee_start(rng)
        keepout = self._gripper_keepout(ee_xy, ee_yaw)
        placed: list[ObjectSpec] = []
        clusters: list[list[int]] = []
        for _ in range(s.n_clusters):
            members = self._place_cluster(rng, placed, keepout)
            if members is None:
                return None
            clusters.append(list(range(len(placed), len(placed) + len(members))))
            placed += members
        for _ in range(int(rng.integers(s.n_objects[0], s.n_objects[1] + 1))):
            obj = self._place_loose(rng, placed, keepout)
            if obj is None:
                return None
            placed.append(obj)
        task = self._task(rng, placed, clusters)
        if task is None:
            return None
        return SceneSpec(tuple(placed), task, tuple(ee_xy), ee_yaw, seed=int(seed), setting=self.name)

    def _task(self, rng: Rng, objs: list[ObjectSpec], clusters: list[list[int]]) -> TaskSpec | None:
        s = self.setting
        if s.task == "displacement":
            src = int(rng.integers(len(objs)))
            others = [o for i, o in enumerate(objs) if i != src]
            for _ in range(_PLACE_TRIES):
                d = rng.uniform(*s.goal_distance_m)
                a = rng.uniform(-math.pi, math.pi)
                goal = np.array([objs[src].x_m, objs[src].y_m]) + d * np.array([math.cos(a), math.sin(a)])
                if self._goal_ok(objs[src], goal, others):
                    return TaskSpec("displacement", src, goal_xy_m=(float(goal[0]), float(goal[1])))
            return None
        if s.task == "grouping":
            for _ in range(_PLACE_TRIES):
                src, tgt = (int(i) for i in rng.choice(len(objs), size=2, replace=False))
                d = math.hypot(objs[src].x_m - objs[tgt].x_m, objs[src].y_m - objs[tgt].y_m)
                if s.group_distance_m[0] <= d <= s.group_distance_m[1]:
                    return TaskSpec("grouping", src, target_index=tgt)
            return None
        cluster = clusters[int(rng.integers(len(clusters)))]
        src = int(rng.choice(cluster))
        for _ in range(_PLACE_TRIES):
            direction = self._push_direction(rng, objs, cluster, src)
            end = np.array([objs[src].x_m, objs[src].y_m]) + s.singulation_push_m * direction
            outside_cluster = [o for i, o in enumerate(objs) if i not in cluster]
            if self._goal_ok(objs[src], end, outside_cluster):
                return TaskSpec("singulation", src, direction_xy=(float(direction[0]), float(direction[1])))
        return None

    def _push_direction(self, rng: Rng, objs: list[ObjectSpec], cluster: list[int], src: int) -> np.ndarray:
        """Away from the cluster: along the source's long axis (either way), or outwards across the
        stack for an outer member; a random deviation of up to 25 degrees."""
        o = objs[src]
        along = np.array([math.cos(o.theta_rad), math.sin(o.theta_rad)])
        centroid = np.mean([[objs[i].x_m, objs[i].y_m] for i in cluster], axis=0)
        out = np.array([o.x_m, o.y_m]) - centroid
        across = np.array([-along[1], along[0]])
        options = [along, -along]
        if abs(float(out @ across)) > 0.5 * o.size_m[1]:
            options.append(across * np.sign(out @ across))
        base = options[int(rng.integers(len(options)))]
        a = math.atan2(base[1], base[0]) + rng.uniform(-math.radians(25), math.radians(25))
        return np.array([math.cos(a), math.sin(a)])


class MixtureSampler:
    """Picks one of several samplers per seed (by weight), then samples that one with the same seed."""

    def __init__(
        self, components: Mapping[str, SceneSampler], weights: Mapping[str, float], name: str
    ) -> None:
        if set(components) != set(weights) or not components:
            raise ValueError(
                f"mixture components {sorted(components)} and weights {sorted(weights)} must match"
            )
        self.components = dict(components)
        self.names = sorted(components)
        w = np.array([float(weights[n]) for n in self.names])
        if np.any(w <= 0):
            raise ValueError(f"mixture weights must be positive, got {dict(weights)}")
        self.probs = w / w.sum()
        self.name = name
        self.split = next(iter(components.values())).split

    def sample(self, seed: int) -> SceneSpec:
        if int(seed) != seed or seed < 0:
            raise ValueError(f"scene seed must be a non-negative int, got {seed!r}")
        rng = np.random.default_rng(
            np.random.SeedSequence([SPLITS[self.split], zlib.crc32(self.name.encode()), int(seed)])
        )
        return self.components[self.names[int(rng.choice(len(self.names), p=self.probs))]].sample(seed)


UNSEEN = ObjectDistribution(size_m=UNSEEN_BLOCK_SIZE_M)

SCENE_PRESETS: dict[str, SceneSetting] = {
    # Training distributions (paper, Sec. IV-B): 200 / 200 / 150 episodes.
    "train/displacement": SceneSetting("displacement", (1, 3)),
    "train/grouping": SceneSetting("grouping", (2, 4)),
    "train/singulation": SceneSetting("singulation", (0, 0), n_clusters=1),
    # Table I: 1 object / 2 objects / a cluster of 3.
    "table1/displacement": SceneSetting("displacement", (1, 1)),
    "table1/grouping": SceneSetting("grouping", (2, 2)),
    "table1/singulation": SceneSetting("singulation", (0, 0), n_clusters=1),
    # Table II clutter: 3 and 5 objects; two clusters of 3.
    "table2/displacement_3": SceneSetting("displacement", (3, 3)),
    "table2/displacement_5": SceneSetting("displacement", (5, 5)),
    "table2/grouping_3": SceneSetting("grouping", (3, 3)),
    "table2/grouping_5": SceneSetting("grouping", (5, 5)),
    "table2/singulation_2clusters": SceneSetting("singulation", (0, 0), n_clusters=2),
    # Unseen objects (115 x 34 x 34 mm), Table I settings.
    "unseen/displacement": SceneSetting("displacement", (1, 1), objects=UNSEEN),
    "unseen/grouping": SceneSetting("grouping", (2, 2), objects=UNSEEN),
    "unseen/singulation": SceneSetting("singulation", (0, 0), n_clusters=1, objects=UNSEEN),
}

MIXTURES: dict[str, dict[str, float]] = {
    "train/mixed": {"train/displacement": 200, "train/grouping": 200, "train/singulation": 150},
    "table1/mixed": {"table1/displacement": 1, "table1/grouping": 1, "table1/singulation": 1},
    "table2/mixed": {
        "table2/displacement_3": 1,
        "table2/displacement_5": 1,
        "table2/grouping_3": 1,
        "table2/grouping_5": 1,
        "table2/singulation_2clusters": 1,
    },
    "unseen/mixed": {"unseen/displacement": 1, "unseen/grouping": 1, "unseen/singulation": 1},
}


def preset_names() -> list[str]:
    """All preset names, single settings and mixtures."""
    return sorted([*SCENE_PRESETS, *MIXTURES])


def scene_sampler(
    name: str, env: EnvConfig | None = None, split: str = "train"
) -> SceneSampler | MixtureSampler:
    """The sampler of preset ``name`` (see ``preset_names()``) for ``env``'s geometry and seed stream ``split``."""
    if name in SCENE_PRESETS:
        return SceneSampler(SCENE_PRESETS[name], env, split, name)
    if name in MIXTURES:
        parts = {n: SceneSampler(SCENE_PRESETS[n], env, split, n) for n in MIXTURES[name]}
        return MixtureSampler(parts, MIXTURES[name], name)
    raise ValueError(f"scene preset must be one of {preset_names()}, got {name!r}")
