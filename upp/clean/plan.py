"""The table-cleaning plan: a strict JSON schema, its parser and its semantic checks.

A plan names the objects it sees (ids ``0..n-1`` and one image point each) and a sequence of steps
from a closed vocabulary::

    {"reasoning": "short, first",
     "objects": [{"id": 0, "point": [512, 233]}, ...],
     "plan": [{"op": "group", "targets": [0, 1]}, {"op": "grasp", "target": 0}, ...],
     "done": false}

``group(t1, t2)`` pushes t1 to t2 (the pushing policy, prompt u1 = point(t1), u2 = point(t2));
``grasp(t)`` picks t, with whatever was grouped with it. Every planner (oracle, VLM-like, VLM)
returns a :class:`Plan` that :func:`validate_plan` accepted; a reply that fails raises
:class:`PlanError` whose message names the problem (fed back to the VLM on a retry).

Checks after the schema (``additionalProperties: false`` everywhere, ops from the vocabulary):
ids unique and ``0..n-1``; every point inside the image and on the table, points apart; group
targets two distinct known ids; no step refers to an object already removed (a grasp removes its
target and everything grouped with it); at most ``2 n`` steps; every object covered.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

OPS: tuple[str, ...] = ("group", "grasp")
"""The closed vocabulary of plan steps."""
MIN_POINT_SEPARATION_PX = 3.0
"""Two objects' points closer than this name one object twice."""

PLAN_SCHEMA: dict[str, Any] = {
    "type": "object",
    "additionalProperties": False,
    "required": ["reasoning", "objects", "plan", "done"],
    "properties": {
        "reasoning": {"type": "string"},
        "objects": {
            "type": "array",
            "items": {
                "type": "object",
                "additionalProperties": False,
                "required": ["id", "point"],
                "properties": {
                    "id": {"type": "integer", "minimum": 0},
                    "point": {"type": "array", "items": {"type": "integer"}, "minItems": 2, "maxItems": 2},
                },
            },
        },
        "plan": {
            "type": "array",
            "items": {
                "anyOf": [
                    {
                        "type": "object",
                        "additionalProperties": False,
                        "required": ["op", "targets"],
                        "properties": {
                            "op": {"const": "group"},
                            "targets": {
                                "type": "array",
                                "items": {"type": "integer"},
                                "minItems": 2,
                                "maxItems": 2,
                            },
                        },
                    },
                    {
                        "type": "object",
                        "additionalProperties": False,
                        "required": ["op", "target"],
                        "properties": {"op": {"const": "grasp"}, "target": {"type": "integer"}},
                    },
                ]
            },
        },
        "done": {"type": "boolean"},
    },
}
"""The JSON schema sent as structured output (``response_format``) where the server supports it."""


class PlanError(ValueError):
    """A plan (or a planner's reply) that fails the schema or a semantic check."""


@dataclass(frozen=True)
class PlanObject:
    """An object the planner sees: its id and an image point on it (px, continuous)."""

    id: int
    point_px: tuple[float, float]


@dataclass(frozen=True)
class Step:
    """``group`` with two targets (source, target) or ``grasp`` with one."""

    op: str
    targets: tuple[int, ...]

    def __post_init__(self) -> None:
        if self.op not in OPS or len(self.targets) != (2 if self.op == "group" else 1):
            raise PlanError(f"a step is group(t1, t2) or grasp(t), got {self.op}{self.targets}")

    def __str__(self) -> str:
        return f"{self.op.capitalize()}({', '.join(str(t) for t in self.targets)})"


@dataclass(frozen=True)
class Plan:
    """A validated plan: objects (ids ``0..n-1``), steps, and the planner's short reasoning."""

    objects: tuple[PlanObject, ...]
    steps: tuple[Step, ...]
    reasoning: str = ""
    source: str = ""
    """Who made it: ``oracle``, ``vlm``, ``vlm(fallback: oracle)``..."""

    def point(self, object_id: int) -> tuple[float, float]:
        return next(o.point_px for o in self.objects if o.id == object_id)

    def to_json(self) -> dict[str, Any]:
        """The plan in the schema's format (points rounded to integers)."""
        return {
            "reasoning": self.reasoning,
            "objects": [
                {"id": o.id, "point": [round(o.point_px[0]), round(o.point_px[1])]} for o in self.objects
            ],
            "plan": [
                {"op": "group", "targets": list(s.targets)}
                if s.op == "group"
                else {"op": "grasp", "target": s.targets[0]}
                for s in self.steps
            ],
            "done": not self.steps,
        }

    def describe(self) -> str:
        return " -> ".join(str(s) for s in self.steps) or "(nothing left)"


@dataclass(frozen=True)
class PlanContext:
    """What a plan is checked against: the image size, a test of "this pixel shows the table top"
    (None: inside the image is enough), the number of objects expected (None: any), and how the
    replies give points (``pixel``, or ``relative1000``: 0-1000 of the image, x then y, as
    Qwen-VL models answer)."""

    image_size: tuple[int, int]
    on_table: Callable[[tuple[float, float]], bool] | None = None
    n_objects: int | None = None
    point_format: str = "pixel"

    def __post_init__(self) -> None:
        if self.point_format not in ("pixel", "relative1000"):
            raise ValueError(f"point_format must be 'pixel' or 'relative1000', got {self.point_format!r}")

    def to_pixels(self, point: Sequence[float]) -> tuple[float, float]:
        if self.point_format == "pixel":
            return float(point[0]), float(point[1])
        w, h = self.image_size
        return float(point[0]) * (w - 1) / 1000.0, float(point[1]) * (h - 1) / 1000.0


def extract_json(text: str) -> Any:
    """The JSON object in a model's reply: the whole text, else the body of a ```json fence, else
    the first balanced ``{...}``. PlanError when none parses."""
    if not isinstance(text, str) or not text.strip():
        raise PlanError("the reply is empty; expected one JSON object")
    candidates = [text.strip()]
    candidates += re.findall(r"```(?:json)?\s*(.*?)```", text, flags=re.DOTALL)
    start = text.find("{")
    if start >= 0:
        depth = 0
        for k, ch in enumerate(text[start:], start):
            depth += {"{": 1, "}": -1}.get(ch, 0)
            if depth == 0:
                candidates.append(text[start : k + 1])
                break
    last: Exception | None = None
    for c in candidates:
        try:
            return json.loads(c)
        except json.JSONDecodeError as err:
            last = err
    raise PlanError(f"the reply holds no valid JSON object ({last}); reply starts {text[:80]!r}")


def _keys(where: str, obj: Any, required: set[str], optional: set[str] = frozenset()) -> None:
    if not isinstance(obj, dict):
        raise PlanError(f"{where} must be a JSON object, got {type(obj).__name__}: {obj!r:.80}")
    missing = sorted(required - set(obj))
    extra = sorted(set(obj) - required - set(optional))
    if missing:
        raise PlanError(f"{where} is missing {missing}")
    if extra:
        raise PlanError(f"{where} has unknown keys {extra}; allowed: {sorted(required | set(optional))}")


def _int(where: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise PlanError(f"{where} must be an integer, got {v!r}")
    return v


def _objects(raw: Any, ctx: PlanContext) -> tuple[PlanObject, ...]:
    if not isinstance(raw, list) or not raw:
        raise PlanError(f"'objects' must be a non-empty list, got {raw!r:.80}")
    objs = []
    for k, o in enumerate(raw):
        _keys(f"objects[{k}]", o, {"id", "point"})
        oid = _int(f"objects[{k}].id", o["id"])
        p = o["point"]
        if not (
            isinstance(p, list)
            and len(p) == 2
            and all(isinstance(c, int | float) and not isinstance(c, bool) for c in p)
        ):
            raise PlanError(f"objects[{k}].point must be two numbers [x, y], got {p!r}")
        if not all(math.isfinite(c) for c in p):
            raise PlanError(f"objects[{k}].point must be finite, got {p!r}")
        px = ctx.to_pixels(p)
        w, h = ctx.image_size
        if not (0 <= px[0] < w and 0 <= px[1] < h):
            raise PlanError(
                f"objects[{k}] (id {oid}) point {p} is outside the {w}x{h} image"
                + (" (points are 0-1000 relative coordinates)" if ctx.point_format == "relative1000" else "")
            )
        if ctx.on_table is not None and not ctx.on_table(px):
            raise PlanError(f"objects[{k}] (id {oid}) point {p} does not show the table top")
        objs.append(PlanObject(oid, px))
    ids = sorted(o.id for o in objs)
    if ids != list(range(len(objs))):
        raise PlanError(f"object ids must be unique and 0..{len(objs) - 1}, got {[o.id for o in objs]}")
    if ctx.n_objects is not None and len(objs) != ctx.n_objects:
        raise PlanError(f"the table holds {ctx.n_objects} objects, the reply names {len(objs)}")
    for a in objs:
        for b in objs:
            if a.id < b.id and math.dist(a.point_px, b.point_px) < MIN_POINT_SEPARATION_PX:
                raise PlanError(
                    f"objects {a.id} and {b.id} have the same point {a.point_px}: one object named twice?"
                )
    return tuple(objs)


def _steps(raw: Any, n: int) -> tuple[Step, ...]:
    if not isinstance(raw, list):
        raise PlanError(f"'plan' must be a list of steps, got {raw!r:.80}")
    if len(raw) > 2 * n:
        raise PlanError(f"'plan' has {len(raw)} steps; at most 2 per object ({2 * n})")
    steps = []
    for k, s in enumerate(raw):
        if not isinstance(s, dict) or "op" not in s:
            raise PlanError(f"plan[{k}] must be an object with an 'op', got {s!r:.80}")
        op = s["op"]
        if op not in OPS:
            raise PlanError(f"plan[{k}].op must be one of {list(OPS)}, got {op!r}")
        if op == "group":
            _keys(f"plan[{k}] (group)", s, {"op", "targets"})
            t = s["targets"]
            if not (isinstance(t, list) and len(t) == 2):
                raise PlanError(f"plan[{k}].targets must be two object ids, got {t!r}")
            targets = (_int(f"plan[{k}].targets[0]", t[0]), _int(f"plan[{k}].targets[1]", t[1]))
            if targets[0] == targets[1]:
                raise PlanError(
                    f"plan[{k}] groups object {targets[0]} with itself; group needs two distinct ids"
                )
        else:
            _keys(f"plan[{k}] (grasp)", s, {"op", "target"})
            targets = (_int(f"plan[{k}].target", s["target"]),)
        for t in targets:
            if not 0 <= t < n:
                raise PlanError(f"plan[{k}] refers to object {t}, not among the ids 0..{n - 1}")
        steps.append(Step(op, targets))
    return tuple(steps)


def check_sequence(steps: Sequence[Step], n: int) -> None:
    """No step refers to a removed object (a grasp removes its target's group); every object is
    removed by the end."""
    group_of = {i: {i} for i in range(n)}
    removed: set[int] = set()
    for k, s in enumerate(steps):
        gone = [t for t in s.targets if t in removed]
        if gone:
            raise PlanError(f"plan[{k}] {s} refers to object {gone[0]}, already removed by an earlier grasp")
        if s.op == "group":
            merged = group_of[s.targets[0]] | group_of[s.targets[1]]
            for i in merged:
                group_of[i] = merged
        else:
            removed |= group_of[s.targets[0]]
    left = sorted(set(range(n)) - removed)
    if left:
        raise PlanError(f"the plan leaves objects {left} on the table; every object must be grasped")


def validate_plan(data: Any, ctx: PlanContext, source: str = "") -> Plan:
    """A :class:`Plan` from parsed JSON ``data``, or PlanError naming the first problem."""
    _keys("the reply", data, {"objects", "plan"}, {"reasoning", "done"})
    reasoning = data.get("reasoning", "")
    if not isinstance(reasoning, str):
        raise PlanError(f"'reasoning' must be a string, got {reasoning!r:.80}")
    if "done" in data and not isinstance(data["done"], bool):
        raise PlanError(f"'done' must be true or false, got {data['done']!r}")
    objects = _objects(data["objects"], ctx)
    steps = _steps(data["plan"], len(objects))
    check_sequence(steps, len(objects))
    return Plan(objects, steps, reasoning, source)


def parse_reply(text: str, ctx: PlanContext, source: str = "") -> Plan:
    """A model's reply text -> validated :class:`Plan` (code fences and chatter around the JSON allowed)."""
    return validate_plan(extract_json(text), ctx, source)
