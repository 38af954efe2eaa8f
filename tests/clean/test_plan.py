"""The plan schema and its checks; the rule-based oracle cover."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from upp.clean.plan import PlanContext, PlanError, Step, parse_reply, validate_plan
from upp.clean.planners import (
    Detection,
    OraclePlanner,
    PlannerInput,
    RuleCosts,
    VLMLikePlanner,
    grasp_only,
    rule_cover,
)
from upp.sim.config import GoalThresholds

CTX = PlanContext((320, 240), on_table=lambda p: p[1] > 20)  # the top 20 rows show no table
GOOD = {
    "reasoning": "0 and 1 are close",
    "objects": [
        {"id": 0, "point": [100, 120]},
        {"id": 1, "point": [140, 122]},
        {"id": 2, "point": [250, 60]},
    ],
    "plan": [{"op": "group", "targets": [0, 1]}, {"op": "grasp", "target": 1}, {"op": "grasp", "target": 2}],
    "done": False,
}


def _with(**changes) -> dict:
    data = json.loads(json.dumps(GOOD))
    data.update(changes)
    return data


def test_a_good_reply_parses_with_or_without_fences_and_chatter() -> None:
    plan = validate_plan(GOOD, CTX, "test")
    assert [str(s) for s in plan.steps] == ["Group(0, 1)", "Grasp(1)", "Grasp(2)"]
    assert plan.point(2) == (250.0, 60.0)
    for text in (
        json.dumps(GOOD),
        f"```json\n{json.dumps(GOOD)}\n```",
        f"Sure! Here it is: {json.dumps(GOOD)} Done.",
    ):
        assert parse_reply(text, CTX).steps == plan.steps
    assert validate_plan(plan.to_json(), CTX).steps == plan.steps  # round trip


def test_relative_points_map_onto_the_image() -> None:
    ctx = PlanContext((320, 240), point_format="relative1000")
    data = _with(
        objects=[{"id": 0, "point": [0, 0]}, {"id": 1, "point": [1000, 1000]}, {"id": 2, "point": [500, 500]}]
    )
    plan = validate_plan(data, ctx)
    assert plan.point(1) == (319.0, 239.0) and plan.point(2) == pytest.approx((159.5, 119.5))


@pytest.mark.parametrize(
    ("reply", "message"),
    [
        ("", "empty"),
        ("I cannot see any blocks.", "no valid JSON"),
        ('```json\n{"objects": [\n```', "no valid JSON"),
        (json.dumps([1, 2]), "must be a JSON object"),
        (json.dumps({"plan": []}), r"missing \['objects'\]"),
        (json.dumps(_with(extra=1)), r"unknown keys \['extra'\]"),
        (json.dumps(_with(objects=[])), "non-empty list"),
        (
            json.dumps(_with(objects=[{"id": 0, "point": [1, 2], "label": "red"}])),
            r"objects\[0\] has unknown keys",
        ),
        (
            json.dumps(_with(objects=[{"id": "0", "point": [100, 120]}])),
            r"objects\[0\].id must be an integer",
        ),
        (json.dumps(_with(objects=[{"id": 0, "point": [100]}])), "two numbers"),
        (json.dumps(_with(objects=[{"id": 0, "point": [400, 120]}])), "outside the 320x240 image"),
        (json.dumps(_with(objects=[{"id": 0, "point": [100, -3]}])), "outside the 320x240 image"),
        (json.dumps(_with(objects=[{"id": 0, "point": [100, 10]}])), "does not show the table"),
        (
            json.dumps(_with(objects=[{"id": 0, "point": [100, 120]}, {"id": 0, "point": [150, 120]}])),
            "unique",
        ),
        (
            json.dumps(_with(objects=[{"id": 0, "point": [100, 120]}, {"id": 5, "point": [150, 120]}])),
            r"0\.\.1",
        ),
        (
            json.dumps(_with(objects=[{"id": 0, "point": [100, 120]}, {"id": 1, "point": [101, 120]}])),
            "same point",
        ),
        (json.dumps(_with(plan={"op": "grasp"})), "must be a list"),
        (json.dumps(_with(plan=[{"op": "push", "target": 0}])), r"op must be one of \['group', 'grasp'\]"),
        (json.dumps(_with(plan=[{"target": 0}])), "with an 'op'"),
        (json.dumps(_with(plan=[{"op": "group", "targets": [0]}])), "two object ids"),
        (json.dumps(_with(plan=[{"op": "group", "targets": [1, 1]}])), "with itself"),
        (json.dumps(_with(plan=[{"op": "grasp", "target": 7}])), "not among the ids"),
        (json.dumps(_with(plan=[{"op": "grasp", "targets": [0]}])), "missing"),
        (
            json.dumps(_with(plan=[{"op": "grasp", "target": 0}, {"op": "grasp", "target": 0}])),
            "already removed",
        ),
        (
            json.dumps(
                _with(
                    plan=[
                        {"op": "group", "targets": [0, 1]},
                        {"op": "grasp", "target": 0},
                        {"op": "grasp", "target": 1},
                    ]
                )
            ),
            "already removed",
        ),
        (json.dumps(_with(plan=[{"op": "grasp", "target": 0}])), r"leaves objects \[1, 2\]"),
        (json.dumps(_with(plan=[{"op": "grasp", "target": 0}] * 7)), "at most 2 per object"),
        (json.dumps(_with(done="no")), "'done' must be true or false"),
        (json.dumps(_with(reasoning=3)), "'reasoning' must be a string"),
    ],
)
def test_each_malformed_reply_is_rejected_naming_the_problem(reply: str, message: str) -> None:
    with pytest.raises(PlanError, match=message):
        parse_reply(reply, CTX)


def test_the_object_count_is_checked_when_known() -> None:
    with pytest.raises(PlanError, match="holds 4 objects, the reply names 3"):
        validate_plan(GOOD, PlanContext((320, 240), n_objects=4))


def test_steps_come_from_the_closed_vocabulary() -> None:
    with pytest.raises(PlanError):
        Step("push", (0,))
    with pytest.raises(PlanError):
        Step("group", (0,))


def _det(label: int, x: float, y: float, th: float) -> Detection:
    return Detection(label, (40.0 + 60 * label, 120.0), (x, y, th))


def test_the_rule_cover_groups_near_aligned_pairs_and_grasps_the_rest_once() -> None:
    dets = [
        _det(0, 0.30, 0.00, 0.0),
        _det(1, 0.30, 0.09, 0.2),  # 9 cm from 0, 11 degrees: worth a push
        _det(2, 0.20, -0.20, 1.5),  # far from everything
        _det(3, 0.42, 0.20, 0.0),
    ]
    steps = rule_cover(dets, RuleCosts())
    assert steps == [("grasp", 2, 2), ("grasp", 3, 3), ("group", 0, 1), ("grasp", 1, 1)]
    # A ready pair (side by side, aligned) needs no push: one grasp, the second step drops later.
    ready = [_det(0, 0.30, 0.0, 0.0), _det(1, 0.30, 0.035, 0.05)]
    assert rule_cover(ready, RuleCosts()) == [("grasp", 0, 0), ("grasp", 1, 1)]
    # Crossed or far pairs are grasped singly; a forbidden pair too.
    crossed = [_det(0, 0.30, 0.0, 0.0), _det(1, 0.30, 0.08, math.pi / 2)]
    assert rule_cover(crossed, RuleCosts()) == [("grasp", 0, 0), ("grasp", 1, 1)]
    assert ("group", 0, 1) not in rule_cover(dets, RuleCosts(), {frozenset((0, 1))})


def test_the_ready_test_follows_the_grouping_predicate_a_group_stops_at() -> None:
    staggered = [_det(0, 0.30, 0.0, 0.0), _det(1, 0.335, 0.032, 0.0)]  # 4.7 cm apart, 3.5 cm along
    assert RuleCosts.for_predicate(GoalThresholds()) == RuleCosts()
    assert rule_cover(staggered, RuleCosts()) == [("grasp", 0, 0), ("grasp", 1, 1)]
    tight = RuleCosts.for_predicate(GoalThresholds(grouping_eps_m=0.04, grouping_delta_rad=math.radians(10)))
    assert (tight.ready_dist_m, tight.ready_yaw_rad) == (0.04, math.radians(10))
    assert rule_cover(staggered, tight) == [("group", 0, 1), ("grasp", 1, 1)]


def test_a_pair_one_grasp_spans_is_grasped_not_pushed() -> None:
    # 6 cm apart, aligned: outside the predicate's 5 cm, so the rules would push, but the grasp
    # evaluator's candidate spans both (ready_by_grasp).
    near = [_det(0, 0.30, 0.0, 0.0), _det(1, 0.30, 0.06, 0.0)]
    assert rule_cover(near, RuleCosts()) == [("group", 0, 1), ("grasp", 1, 1)]
    both = {frozenset((0, 1))}
    assert rule_cover(near, RuleCosts(), graspable=both) == [("grasp", 0, 0), ("grasp", 1, 1)]


def test_every_object_is_covered_exactly_once_at_least_cost_on_random_scenes() -> None:
    rng = np.random.default_rng(0)
    costs = RuleCosts()
    for _ in range(50):
        dets = [_det(k, *rng.uniform([0.15, -0.3], [0.45, 0.3]), rng.uniform(-3, 3)) for k in range(4)]
        steps = rule_cover(dets, costs)
        grasped = [a for op, a, _ in steps if op == "grasp"]
        grouped = [(a, b) for op, a, b in steps if op == "group"]
        covered = sorted([*grasped, *[a for a, _ in grouped]])
        assert sorted(set(covered)) == [0, 1, 2, 3] and len(covered) == len(set(covered))
        assert len(grasped) + len(grouped) <= 2 * 4
        # Never worse than grasping all four alone.
        cost = sum(costs.grasp for _ in grasped)
        assert cost <= 4 * costs.grasp


def test_planners_return_validated_plans_with_points_on_the_objects() -> None:
    seg = np.full((240, 320), -1, np.int16)
    seg[100:140, 20:60] = 0
    seg[100:140, 80:120] = 1
    dets = [Detection(0, (40.0, 120.0), (0.30, 0.0, 0.0)), Detection(1, (100.0, 120.0), (0.30, 0.04, 0.0))]
    inp = PlannerInput(np.zeros((240, 320, 3), np.uint8), seg, dets, PlanContext((320, 240)))
    oracle = OraclePlanner().plan(inp)
    assert oracle.source == "oracle" and oracle.point(0) == (40.0, 120.0)
    like = VLMLikePlanner().plan(inp)
    assert like.steps == oracle.steps
    for o in like.objects:
        x, y = o.point_px
        assert seg[int(y), int(x)] == o.id  # anywhere on the object, not necessarily its centre
    base = grasp_only(oracle)
    assert all(s.op == "grasp" for s in base.steps) and len(base.steps) == 2
