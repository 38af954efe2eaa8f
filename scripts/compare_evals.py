"""Print upp-eval results side by side: success % [Wilson 95 %] per task, one column per evaluation.

    python scripts/compare_evals.py "quickstart=outputs/quickstart/eval/eval_table1.json" \\
        "cpu_x3=outputs/quickstart/eval_shipped/eval_table1.json" --shipped cpu_x3

``--shipped NAME`` adds the shipped policy's recorded evaluation (its golden.json, the figures of
its model card) as a further column. The quickstart ends with this table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any


def cell(s: dict[str, Any]) -> str:
    return f"{100 * s['success_rate']:.0f} [{100 * s['ci95_low']:.0f}, {100 * s['ci95_high']:.0f}] (n={s['episodes']})"


def table(columns: dict[str, dict[str, dict[str, Any]]]) -> str:
    tasks = list(dict.fromkeys(t for summary in columns.values() for t in summary))
    lines = [
        "| task | " + " | ".join(columns) + " |",
        "|---|" + "---|" * len(columns),
    ]
    for task in tasks:
        row = [cell(summary[task]) if task in summary else "-" for summary in columns.values()]
        lines.append(f"| {task} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def shipped_summary(name: str) -> tuple[str, dict[str, dict[str, Any]]]:
    from upp.weights import golden

    ev = golden(name)["evaluation"]
    summary = {
        task: {
            "success_rate": t["rate"],
            "ci95_low": t["ci95"][0],
            "ci95_high": t["ci95"][1],
            "episodes": t["episodes"],
        }
        for task, t in ev["tasks"].items()
    }
    return f"{name} (model card)", summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("evals", nargs="+", help="LABEL=path/to/eval_<suite>.json")
    parser.add_argument(
        "--shipped", action="append", default=[], help="add a shipped policy's recorded figures"
    )
    args = parser.parse_args(argv)
    columns: dict[str, dict[str, dict[str, Any]]] = {}
    for item in args.evals:
        label, sep, path = item.partition("=")
        if not sep:
            parser.error(f"{item!r}: give LABEL=PATH")
        result = json.loads(Path(path).read_text())
        columns[label] = result["summary"]
    for name in args.shipped:
        label, summary = shipped_summary(name)
        columns[label] = summary
    print(table(columns))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
