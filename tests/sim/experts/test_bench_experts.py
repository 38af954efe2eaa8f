"""``scripts/bench_experts.py`` runs end to end on a few scenes and prints its JSON report."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.conftest import REPO_ROOT


def test_bench_experts_prints_rates_with_intervals():
    out = subprocess.run(
        [
            sys.executable,
            "scripts/bench_experts.py",
            "--scenes",
            "2",
            "--workers",
            "1",
            "--collect-episodes",
            "0",
        ],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    report = json.loads(out.stdout)["experts"]
    assert "expert episodes" in out.stderr  # the progress bar
    for task in ("displacement", "grouping", "singulation"):
        r = report[task]
        assert r["scenes"] == 2
        successes = round(r["success_rate"] * 2)
        assert len(r["failed_seeds"]) == 2 - successes
        low, high = r["success_ci95"]
        assert 0.0 <= low <= r["success_rate"] <= high <= 1.0
    assert report["wall_time_s"] > 0
