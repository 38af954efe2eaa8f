import importlib.util
import json
from pathlib import Path

import pytest

from tests.conftest import REPO_ROOT
from upp.eval.metrics import summarize

spec = importlib.util.spec_from_file_location("make_tables", REPO_ROOT / "scripts" / "make_tables.py")
make_tables = importlib.util.module_from_spec(spec)
spec.loader.exec_module(make_tables)


def _result(path: Path, suite: str, conditioning: str, tasks, wins: dict[str, int], n: int = 10) -> None:
    records = [
        {"task": row.split("_")[0], "group": row, "success": i < k, "errors": {}, "length": 5}
        for row, k in wins.items()
        for i in range(n)
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        json.dumps(
            {
                "suite": suite,
                "prompt_kind": "human",
                "policy": {
                    "conditioning": conditioning,
                    "objective": "flow_matching",
                    "cfg_scale": 5.0,
                    "tasks": tasks,
                },
                "summary": summarize(records, key="group"),
            }
        )
    )


def test_tables_place_each_run_in_its_paper_row(tmp_path: Path):
    _result(
        tmp_path / "a" / "eval_table1.json",
        "table1",
        "prompt",
        "all",
        {"displacement": 9, "grouping": 7, "singulation": 6},
    )
    _result(
        tmp_path / "b" / "eval_table1.json",
        "table1",
        "goal_image",
        "all",
        {"displacement": 5, "grouping": 4, "singulation": 2},
    )
    _result(
        tmp_path / "c" / "eval_table1.json",
        "table1",
        "prompt",
        "grouping",
        {"displacement": 1, "grouping": 8, "singulation": 0},
    )
    _result(
        tmp_path / "d" / "eval_table2.json", "table2", "prompt", "all", {"displacement_3": 6, "grouping_5": 3}
    )
    out = tmp_path / "tables.md"
    assert make_tables.main([str(tmp_path), "--out", str(out)]) == 0
    text = out.read_text()
    unified = next(line for line in text.splitlines() if line.startswith("| Unified Policy (Ours) | flow"))
    assert "| 90 [" in unified and "| 85 / 70 / 65 |" in unified
    single = next(line for line in text.splitlines() if line.startswith("| Single-Task Policy"))
    # the grouping-only policy fills only its own task's cell
    assert single.count("—") == 2 and "| 80 [" in single
    assert "| displacement_3 | Unified Policy (Ours) | flow_matching, cfg 5.0 | 60 [" in text
    assert "| grouping_3 | Unified Policy (Ours) | flow_matching, cfg 5.0 | — | 70 |" in text


def test_bad_inputs_are_reported(tmp_path: Path):
    bad = tmp_path / "eval_x.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match=r"eval_x\.json"):
        make_tables.load_results([bad])
    with pytest.raises(FileNotFoundError, match="missing"):
        make_tables.load_results([tmp_path / "missing"])
