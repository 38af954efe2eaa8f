"""A plain (not editable) install works from any directory: the configs and the shipped policies
ship inside the package."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

from tests.conftest import REPO_ROOT


def test_a_non_editable_install_runs_the_entry_points_from_another_directory(tmp_path: Path):
    site = tmp_path / "site"
    # A copy of what the package is built from, so that the build leaves nothing in the checkout.
    source = tmp_path / "source"
    shutil.copytree(REPO_ROOT / "upp", source / "upp", ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO_ROOT / name, source / name)
    # No build isolation and no dependencies: nothing is downloaded; the package is built into its
    # own folder, shadowing the editable install.
    pip = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation"]
    res = subprocess.run([*pip, "--target", str(site), str(source)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert (site / "upp" / "conf" / "train.yaml").is_file()
    for file in ("policy.ckpt", "policy.pt", "golden.json", "MODEL_CARD.md"):  # the shipped policies
        assert (site / "upp" / "weights" / "cpu_x3" / file).is_file(), file
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "UPP_CONFIG_DIR"}
    env["PYTHONPATH"] = str(site)

    def run(tool: str, *args: str) -> str:
        out = subprocess.run(
            [sys.executable, str(site / "bin" / tool), *args],
            cwd=elsewhere,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert out.returncode == 0, f"{tool} {args}: {out.stderr[-2000:]}"
        return out.stdout

    job = run("upp-train", "--cfg", "job")
    assert "task_name: train" in job and "_target_: upp.policy.Policy" in job
    help_text = run("upp-eval", "--help")
    assert "Configuration groups" in help_text and "shipped policy by name: " in help_text
    listed = help_text.split("shipped policy by name: ", 1)[1].splitlines()[0]
    assert "cpu_x3" in [name.strip(" ,.") for name in listed.split(",")], listed
    assert "cpu_x3: " in run("upp-weights")
    where = subprocess.run(
        [sys.executable, "-c", "import upp.cli; print(upp.cli.CONFIG_DIR)"],
        cwd=elsewhere,
        env=env,
        capture_output=True,
        text=True,
    )
    assert where.stdout.strip() == str(site / "upp" / "conf")
