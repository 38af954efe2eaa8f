"""Gather ``upp-eval`` results into the paper's Tables I and II and the unseen-object result,
side by side with the paper's real-robot numbers.

    python scripts/make_tables.py outputs/multirun/eval [more dirs or eval_*.json files] [--out tables.md]

Each ``eval_<suite>.json`` says which policy it evaluated (conditioning, objective, training tasks,
CFG scale). Rows: Goal-Image Policy (goal_image, all tasks), Single-Task Policy (prompt, trained on
the row's task alone, evaluated on that task), Unified Policy (prompt, all tasks). When several
runs match a cell (e.g. several CFG scales or seeds), each gets its own column group.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

PAPER_TABLE1 = {
    "Goal-Image Policy": {"displacement": 60, "grouping": 60, "singulation": 30},
    "Single-Task Policy": {"displacement": 75, "grouping": 60, "singulation": 70},
    "Unified Policy (Ours)": {"displacement": 85, "grouping": 70, "singulation": 65},
}
PAPER_TABLE2 = {
    "displacement_3": {"Unified Policy (Ours)": 70, "Goal-Image Policy": 40},
    "displacement_5": {"Unified Policy (Ours)": 50, "Goal-Image Policy": 30},
    "grouping_3": {"Unified Policy (Ours)": 70, "Goal-Image Policy": 40},
    "grouping_5": {"Unified Policy (Ours)": 70, "Goal-Image Policy": 40},
    "singulation_2clusters": {"Unified Policy (Ours)": 50, "Goal-Image Policy": 40},
}
PAPER_UNSEEN = {"displacement": 70, "grouping": 70, "singulation": 80}
TASKS = ("displacement", "grouping", "singulation")


def load_results(paths: Iterable[Path]) -> list[dict[str, Any]]:
    """Every eval_*.json under the given folders (or the files themselves)."""
    files: list[Path] = []
    for p in paths:
        if p.is_dir():
            files += sorted(p.rglob("eval_*.json"))
        elif p.is_file():
            files.append(p)
        else:
            raise FileNotFoundError(f"no such file or folder: {p}")
    out = []
    for f in files:
        try:
            r = json.loads(f.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{f}: not valid JSON ({e})") from e
        if "summary" not in r or "policy" not in r:
            raise ValueError(f"{f}: not an upp-eval result (no 'summary'/'policy')")
        r["_file"] = str(f)
        out.append(r)
    return out


def _tasks(policy: dict[str, Any]) -> str:
    tasks = policy.get("tasks", "all")
    if isinstance(tasks, list):
        return "all" if sorted(tasks) == sorted(TASKS) else "+".join(tasks)
    return str(tasks)


def method_of(policy: dict[str, Any]) -> str | None:
    """The paper's row for a policy, or None when it is none of them (e.g. conditioning none)."""
    cond, tasks = policy.get("conditioning"), _tasks(policy)
    if cond == "goal_image" and tasks == "all":
        return "Goal-Image Policy"
    if cond == "prompt" and tasks == "all":
        return "Unified Policy (Ours)"
    if cond == "prompt" and tasks in TASKS:
        return "Single-Task Policy"
    return None


def variant_of(policy: dict[str, Any]) -> str:
    """What distinguishes runs of the same method: objective and guidance scale."""
    return f"{policy.get('objective', '?')}, cfg {policy.get('cfg_scale', '?')}"


def _cell(summary: dict[str, Any], row: str) -> str:
    s = summary.get(row)
    if s is None:
        return "—"
    return f"{100 * s['success_rate']:.0f} [{100 * s['ci95_low']:.0f}–{100 * s['ci95_high']:.0f}] (n={s['episodes']})"


TASK_COLUMNS = ("method", "variant", "displacement", "grouping", "singulation", "paper D / G / S")


def _header(title: str, columns: tuple[str, ...]) -> list[str]:
    """The title and the header rows of a Markdown table."""
    return [f"### {title}", "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]


def table1(results: list[dict[str, Any]]) -> str:
    cells: dict[tuple[str, str], dict[str, str]] = defaultdict(dict)
    for r in results:
        if r["suite"] != "table1" or r.get("prompt_kind", "human") != "human":
            continue
        method = method_of(r["policy"])
        if method is None:
            continue
        variant = variant_of(r["policy"])
        for task in TASKS:
            if method == "Single-Task Policy" and _tasks(r["policy"]) != task:
                continue
            if task in r["summary"]:
                cells[(method, variant)][task] = _cell(r["summary"], task)
    lines = _header(
        "Table I — success % [Wilson 95% CI] (simulation) vs the paper (real robot, 20 trials)", TASK_COLUMNS
    )
    for (method, variant), row in sorted(cells.items()):
        lines.append(_task_row(method, variant, [row.get(t, "—") for t in TASKS], PAPER_TABLE1[method]))
    return "\n".join(lines) + "\n"


def _task_row(method: str, variant: str, cells: list[str], paper: dict[str, int]) -> str:
    """| method | variant | D | G | S | paper D / G / S |"""
    return (
        f"| {method} | {variant} | "
        + " | ".join(cells)
        + " | "
        + " / ".join(str(paper[t]) for t in TASKS)
        + " |"
    )


def table2(results: list[dict[str, Any]]) -> str:
    lines = _header(
        "Table II — cluttered scenes, success % [95% CI] vs the paper (10 trials)",
        ("setting", "method", "variant", "sim", "paper"),
    )
    for r in sorted(results, key=lambda r: (method_of(r["policy"]) or "", variant_of(r["policy"]))):
        method = method_of(r["policy"])
        if r["suite"] != "table2" or method not in ("Unified Policy (Ours)", "Goal-Image Policy"):
            continue
        for setting, paper in PAPER_TABLE2.items():
            lines.append(
                f"| {setting} | {method} | {variant_of(r['policy'])} | {_cell(r['summary'], setting)} | {paper[method]} |"
            )
    return "\n".join(lines) + "\n"


def unseen(results: list[dict[str, Any]]) -> str:
    lines = _header(
        "Unseen objects (115 x 34 x 34 mm) — success % [95% CI] vs the paper (10 trials)", TASK_COLUMNS
    )
    for r in results:
        method = method_of(r["policy"])
        if r["suite"] != "unseen" or method != "Unified Policy (Ours)":
            continue
        cells = [_cell(r["summary"], t) for t in TASKS]
        lines.append(_task_row(method, variant_of(r["policy"]), cells, PAPER_UNSEEN))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="+", type=Path, help="eval output folders or eval_*.json files")
    parser.add_argument("--out", type=Path, default=None, help="also write the tables to this Markdown file")
    args = parser.parse_args(argv)
    results = load_results(args.paths)
    if not results:
        print(f"no eval_*.json under {[str(p) for p in args.paths]}", file=sys.stderr)
        return 1
    text = "\n".join([table1(results), table2(results), unseen(results)])
    print(text)
    if args.out is not None:
        from upp.fileio import atomic_write_text

        atomic_write_text(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
