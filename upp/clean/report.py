"""Figures of table-cleaning runs: completion rate with its Wilson interval, objects per grasp
(objects delivered / grasp attempts, failed grasps counted, the natural reading of the paper's
figure) with a bootstrap interval over episodes, grasps and pushes per episode, time per episode."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from upp.eval.metrics import wilson_interval

PAPER = {"completion_rate": 0.50, "objects_per_grasp": 1.52, "trials": 10}
"""The paper's result (real robot, Qwen3-VL planner, open loop)."""
BOOTSTRAP = 2000


def _ratio_ci(delivered: np.ndarray, grasps: np.ndarray, seed: int = 0) -> tuple[float | None, float | None]:
    """Percentile bootstrap (95 %) of sum(delivered) / sum(grasps) over episodes (None: no grasps)."""
    if grasps.sum() == 0:
        return None, None
    rng = np.random.default_rng(seed)
    idx = rng.integers(len(grasps), size=(BOOTSTRAP, len(grasps)))
    g = grasps[idx].sum(1)
    r = delivered[idx].sum(1)[g > 0] / g[g > 0]
    return float(np.percentile(r, 2.5)), float(np.percentile(r, 97.5))


def summarize(records: Iterable[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per condition (a record's ``group``): the figures of the module docstring."""
    by: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for r in records:
        by[str(r["group"])].append(r)
    out = {}
    for name, rs in by.items():
        n = len(rs)
        rate = wilson_interval(sum(bool(r["success"]) for r in rs), n)
        delivered = np.array([r["delivered"] for r in rs], dtype=float)
        grasps = np.array([r["grasp_attempts"] for r in rs], dtype=float)
        low, high = _ratio_ci(delivered, grasps)
        pushes = np.array([r["pushes"] for r in rs], dtype=float)
        out[name] = {
            "episodes": n,
            "completion_rate": rate.value,
            "completion_ci95": [rate.low, rate.high],
            # Undefined ratios (no grasps, no pushes) are None (JSON null), never NaN.
            "objects_per_grasp": float(delivered.sum() / grasps.sum()) if grasps.sum() else None,
            "objects_per_grasp_ci95": [low, high],
            "objects_delivered_per_episode": float(delivered.mean()),
            "grasps_per_episode": float(grasps.mean()),
            "pushes_per_episode": float(pushes.mean()),
            "groups_succeeded_per_push": float(sum(r["groups_succeeded"] for r in rs) / pushes.sum())
            if pushes.sum()
            else None,
            "wall_s_per_episode": float(np.mean([r["wall_s"] for r in rs])),
            "sim_s_per_episode": float(np.mean([r["sim_s"] for r in rs])),
            "failures": dict(sorted(_failure_counts(rs).items())),
        }
    return out


def _failure_counts(rs: list[Mapping[str, Any]]) -> dict[str, int]:
    counts: dict[str, int] = defaultdict(int)
    for r in rs:
        if not r["success"]:
            counts[str(r.get("failure") or "objects left").split(":")[0]] += 1
    return counts


def markdown(summary: Mapping[str, Mapping[str, Any]], title: str = "Table cleaning") -> str:
    """A Markdown table of :func:`summarize`, the paper's figures in the last row."""
    lines = [
        f"### {title}",
        "",
        "| condition | completion % [95% CI] | objects / grasp [95% CI] | grasps / ep | pushes / ep | groups ok / push | wall s / ep | episodes |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, s in summary.items():
        lo, hi = s["completion_ci95"]
        glo, ghi = s["objects_per_grasp_ci95"]
        per_grasp = (
            "n/a"
            if s["objects_per_grasp"] is None
            else f"{s['objects_per_grasp']:.2f} [{glo:.2f}, {ghi:.2f}]"
        )
        per_push = (
            "n/a" if s["groups_succeeded_per_push"] is None else f"{s['groups_succeeded_per_push']:.2f}"
        )
        lines.append(
            f"| {name} | {100 * s['completion_rate']:.0f} [{100 * lo:.0f}, {100 * hi:.0f}] "
            f"| {per_grasp} | {s['grasps_per_episode']:.2f} "
            f"| {s['pushes_per_episode']:.2f} | {per_push} | {s['wall_s_per_episode']:.1f} "
            f"| {s['episodes']} |"
        )
    lines.append(
        f"| paper (real robot, Qwen3-VL, open loop) | {100 * PAPER['completion_rate']:.0f} | {PAPER['objects_per_grasp']:.2f} "
        f"| | | | | {PAPER['trials']} |"
    )
    return "\n".join(lines) + "\n"
