"""Cleaning figures: objects per grasp and its interval, undefined ratios as null (never NaN)."""

from __future__ import annotations

import json

import pytest

from upp.clean.report import markdown, summarize


def _rec(group: str, delivered: int, grasps: int, pushes: int, groups_ok: int) -> dict:
    return {
        "group": group,
        "success": delivered == 4,
        "delivered": delivered,
        "grasp_attempts": grasps,
        "pushes": pushes,
        "groups_succeeded": groups_ok,
        "wall_s": 1.0,
        "sim_s": 9.0,
        "failure": "",
    }


def test_ratios_are_exact_and_undefined_ones_are_null_not_nan() -> None:
    records = [_rec("pushed", 4, 2, 2, 2), _rec("pushed", 2, 3, 1, 0), _rec("grasp_only", 4, 4, 0, 0)]
    s = summarize(records)
    assert s["pushed"]["objects_per_grasp"] == pytest.approx(6 / 5)
    assert s["pushed"]["groups_succeeded_per_push"] == pytest.approx(2 / 3)
    lo, hi = s["pushed"]["objects_per_grasp_ci95"]
    assert 2 / 3 <= lo <= 6 / 5 <= hi <= 2.0  # the bootstrap over the two episodes' ratios
    assert s["grasp_only"]["groups_succeeded_per_push"] is None
    json.dumps(s, allow_nan=False)  # strict JSON: no NaN anywhere
    empty = summarize([_rec("none", 0, 0, 0, 0)])["none"]
    assert empty["objects_per_grasp"] is None and empty["objects_per_grasp_ci95"] == [None, None]
    table = markdown(s | {"none": empty})
    assert "nan" not in table and table.count("n/a") == 3
