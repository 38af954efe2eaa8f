"""Planners behind one interface: a table image and detections in, a validated :class:`Plan` out.

- :class:`OraclePlanner` (``oracle``, the default): the simulator's ground truth, each object's
  centroid projected to a pixel, and a rule-based plan that covers every object exactly once at
  the least cost (dynamic programming over subsets): a pair already side by side and aligned is
  one grasp; a pair near and similarly aligned is worth a ``group`` then one grasp when the push
  costs less than the grasp it saves; every other object is grasped alone. It is the upper bound
  the VLM is measured against.
- ``vlm_like``: the same rules, but each object's point is any visible pixel of it, edges and
  corners included (the paper saw the VLM click so), to reproduce its failure mode without a model.
- ``vlm`` (:mod:`upp.clean.vlm`): a model on an OpenAI-compatible server.

Planners see only what a robot would (the image, detections with a point per object); the
oracle's detections also carry the true planar poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from upp.clean.plan import Plan, PlanContext, PlanObject, Step, validate_plan
from upp.sim.config import GoalThresholds, PromptSamplerConfig
from upp.sim.geometry import yaw_diff_mod_pi
from upp.sim.prompts import PromptSampler


@dataclass(frozen=True)
class Detection:
    """One object on the table: its label (the simulator's index), centroid pixel, planar pose
    ``(x_m, y_m, theta_rad)``, and its visible pixels ``(K, 2)`` as (x, y) continuous centres."""

    label: int
    centroid_px: tuple[float, float]
    pose: tuple[float, float, float]
    n_visible_px: int = 0


@dataclass
class PlannerInput:
    """What a planner gets: the table image (H, W, 3) uint8, the segmentation (H, W) int16 (the
    VLM-like clicks sample it; a VLM ignores it), the detections, the plan context, and the
    object pairs that must not be grouped again (their grouping failed too often), and the pairs
    that one grasp already takes together (a multi-object grasp candidate spans both: they need no
    push, whatever the grouping predicate says)."""

    image: np.ndarray
    segmentation: np.ndarray
    detections: list[Detection]
    context: PlanContext
    forbidden_groups: set[frozenset[int]] = field(default_factory=set)
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    graspable_pairs: set[frozenset[int]] = field(default_factory=set)


class Planner(Protocol):
    name: str

    def plan(self, inp: PlannerInput) -> Plan: ...


@dataclass(frozen=True)
class RuleCosts:
    """Costs of the rule-based cover (in grasps). A pair is ``ready`` (one grasp takes both) when
    its centres are within ``ready_dist_m`` and its yaws within ``ready_yaw_rad``; a pair is worth
    grouping when ``push_base + push_per_m * distance + push_per_rad * yaw difference`` is below
    one grasp and it lies within ``group_max_dist_m`` and ``group_max_yaw_rad``. The ready
    thresholds are the grouping predicate's (``upp.sim.config.GoalThresholds``: 5 cm, 15 degrees),
    so that a pair the policy has grouped is grasped, not pushed again."""

    grasp: float = 1.0
    push_base: float = 0.3
    push_per_m: float = 2.0
    push_per_rad: float = 0.6
    ready_dist_m: float = 0.05
    ready_yaw_rad: float = math.radians(15.0)
    group_max_dist_m: float = 0.22
    group_max_yaw_rad: float = math.radians(60.0)

    @classmethod
    def for_predicate(cls, thresholds: GoalThresholds) -> RuleCosts:
        """The default costs with the ready test set to ``thresholds``' grouping predicate (the
        one a Group stops at), so that a tighter predicate tightens both together."""
        return cls(ready_dist_m=thresholds.grouping_eps_m, ready_yaw_rad=thresholds.grouping_delta_rad)


def pair_option(
    a: Detection, b: Detection, costs: RuleCosts, graspable: bool = False
) -> tuple[float, list[tuple[str, int, int]]] | None:
    """(cost, steps) of clearing the pair ``a, b`` together, or None when it is not worth it.
    ``graspable``: a grasp candidate already spans both (ready, whatever the thresholds say)."""
    d = math.dist(a.pose[:2], b.pose[:2])
    dyaw = float(yaw_diff_mod_pi(a.pose[2], b.pose[2]))
    if graspable or (d <= costs.ready_dist_m and dyaw <= costs.ready_yaw_rad):
        # One grasp takes both; the second step is dropped when its target has gone with the first.
        return costs.grasp, [("grasp", a.label, a.label), ("grasp", b.label, b.label)]
    if d > costs.group_max_dist_m or dyaw > costs.group_max_yaw_rad:
        return None
    push = costs.push_base + costs.push_per_m * d + costs.push_per_rad * dyaw
    if push >= costs.grasp:
        return None
    return push + costs.grasp, [("group", a.label, b.label), ("grasp", b.label, b.label)]


def rule_cover(
    dets: list[Detection],
    costs: RuleCosts,
    forbidden: set[frozenset[int]] = frozenset(),
    graspable: set[frozenset[int]] = frozenset(),
) -> list[tuple[str, int, int]]:
    """The cheapest cover of all objects by singles and pairs (each object exactly once), by
    dynamic programming over subsets; steps as (op, label, label), ready pairs and singles
    first, pushes last (the push then meets the fewest other objects). Pairs in ``graspable``
    are ready (one grasp takes both)."""
    n = len(dets)
    full = (1 << n) - 1
    best: list[tuple[float, list[list[tuple[str, int, int]]]] | None] = [None] * (1 << n)
    best[0] = (0.0, [])
    for mask in range(1 << n):
        if best[mask] is None or mask == full:
            continue
        i = next(k for k in range(n) if not mask >> k & 1)  # the lowest uncovered object
        options = [((1 << i), costs.grasp, [("grasp", dets[i].label, dets[i].label)])]
        for j in range(i + 1, n):
            pair = frozenset((dets[i].label, dets[j].label))
            if mask >> j & 1 or (pair in forbidden and pair not in graspable):
                continue
            opt = pair_option(dets[i], dets[j], costs, pair in graspable)
            if opt is not None:
                options.append(((1 << i) | (1 << j), *opt))
        for bits, cost, steps in options:
            total = best[mask][0] + cost
            cur = best[mask | bits]
            if cur is None or total < cur[0] - 1e-12:
                best[mask | bits] = (total, [*best[mask][1], steps])
    chunks = best[full][1]
    chunks.sort(key=lambda c: c[0][0] == "group")  # stable: pushes last
    return [s for c in chunks for s in c]


def _plan_from_rules(
    inp: PlannerInput, points: dict[int, tuple[float, float]], costs: RuleCosts, source: str
) -> Plan:
    """The rule cover as a validated plan with ids ``0..n-1`` in detection order."""
    dets = inp.detections
    ids = {d.label: k for k, d in enumerate(dets)}
    objects = tuple(PlanObject(ids[d.label], points[d.label]) for d in dets)
    steps = tuple(
        Step("group", (ids[a], ids[b])) if op == "group" else Step("grasp", (ids[a],))
        for op, a, b in rule_cover(dets, costs, inp.forbidden_groups, inp.graspable_pairs)
    )
    reasoning = "rule-based cover: ready pairs and singles grasped, near aligned pairs grouped"
    if not objects:
        return Plan((), (), reasoning, source)
    data = Plan(objects, steps, reasoning, source).to_json()
    for o, raw in zip(objects, data["objects"], strict=True):
        raw["point"] = list(o.point_px)  # the same checks as a model's reply, on the exact points
    return validate_plan(data, inp.context, source)


@dataclass
class OraclePlanner:
    """Ground-truth points (projected centroids) and the rule-based cover."""

    costs: RuleCosts = field(default_factory=RuleCosts)
    name: str = "oracle"

    def plan(self, inp: PlannerInput) -> Plan:
        return _plan_from_rules(inp, {d.label: d.centroid_px for d in inp.detections}, self.costs, self.name)


@dataclass
class VLMLikePlanner:
    """The oracle's rules with VLM-like points: any visible pixel of each object."""

    costs: RuleCosts = field(default_factory=RuleCosts)
    name: str = "vlm_like"

    def plan(self, inp: PlannerInput) -> Plan:
        sampler = PromptSampler(PromptSamplerConfig(kind="vlm", min_visible_px=1))
        points = {d.label: sampler.object_pixel(inp.segmentation, d.label, inp.rng) for d in inp.detections}
        return _plan_from_rules(inp, points, self.costs, self.name)


def grasp_only(plan: Plan) -> Plan:
    """The grasp-only baseline: the same objects, each grasped alone (no ``group``)."""
    steps = tuple(Step("grasp", (o.id,)) for o in plan.objects)
    return Plan(plan.objects, steps, "grasp-only baseline", f"{plan.source}+grasp_only")
