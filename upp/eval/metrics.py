"""Success rates with Wilson score intervals, and per-task summaries of episode records."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Rate:
    """``successes`` out of ``n`` with its Wilson score interval ``[low, high]``."""

    successes: int
    n: int
    low: float
    high: float

    @property
    def value(self) -> float:
        return self.successes / self.n if self.n else float("nan")


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> Rate:
    """Wilson score interval for a binomial proportion (default 95 %).

    Unlike the normal approximation it stays inside [0, 1] and is sensible at 0 or n successes,
    which matters for the 10-50 trial evaluations of this field.
    """
    if n <= 0:
        raise ValueError(f"need at least one trial, got n={n}")
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n={n}], got {successes}")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return Rate(successes, n, low, high)


def summarize(records: Iterable[Mapping[str, Any]], key: str = "task") -> dict[str, dict[str, Any]]:
    """Per-``key`` (task, or suite row) success rate with its interval, episode count, mean length
    and mean of every continuous error.

    Each record needs ``key`` (falling back to ``task`` when empty) and ``success``; numeric
    entries of its ``errors`` mapping are averaged.
    """
    by_task: dict[str, list[Mapping[str, Any]]] = defaultdict(list)
    for r in records:
        by_task[str(r.get(key) or r["task"])].append(r)
    out: dict[str, dict[str, Any]] = {}
    for task, rs in sorted(by_task.items()):
        rate = wilson_interval(sum(bool(r["success"]) for r in rs), len(rs))
        errors: dict[str, list[float]] = defaultdict(list)
        for r in rs:
            for k, v in (r.get("errors") or {}).items():
                if isinstance(v, int | float) and math.isfinite(v):
                    errors[k].append(float(v))
        out[task] = {
            "success_rate": rate.value,
            "ci95_low": rate.low,
            "ci95_high": rate.high,
            "successes": rate.successes,
            "episodes": rate.n,
            "mean_errors": {k: sum(v) / len(v) for k, v in sorted(errors.items())},
            "mean_length": sum(int(r.get("length", 0)) for r in rs) / len(rs),
            "errored": sum(1 for r in rs if r.get("failure") == "error"),
        }
    return out


def markdown_table(summary: Mapping[str, Mapping[str, Any]], title: str = "") -> str:
    """A Markdown table: task | success % [95 % CI] | episodes | mean errors."""
    lines = [f"### {title}", ""] if title else []
    lines += ["| task | success % | 95% CI | episodes | mean errors |", "|---|---|---|---|---|"]
    for task, s in summary.items():
        errs = ", ".join(f"{k}={v:.3g}" for k, v in s["mean_errors"].items())
        errored = f" ({s['errored']} errored)" if s.get("errored") else ""
        lines.append(
            f"| {task} | {100 * s['success_rate']:.0f} | [{100 * s['ci95_low']:.0f}, {100 * s['ci95_high']:.0f}]"
            f" | {s['episodes']}{errored} | {errs} |"
        )
    return "\n".join(lines) + "\n"
