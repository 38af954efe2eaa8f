"""Test-wide settings: headless rendering, offline logging, small thread pools."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("WANDB_SILENT", "true")
os.environ.setdefault("HYDRA_FULL_ERROR", "1")

import pytest
import torch

# Tests run small ops: one intra-op thread avoids OpenMP oversubscription on 2-core machines.
torch.set_num_threads(1)

REPO_ROOT = Path(__file__).resolve().parent.parent
TESTS_DIR = Path(__file__).resolve().parent

# Float32 oracles (see tests/numeric.py): CI runs these with the CPU capability forced down too.
NUMERIC_TESTS = (
    "golden/",
    "models/",
    "objectives/",
    "perception/test_camera_policy.py",
    "eval/test_agent.py",
    "test_export.py",
    "test_export_job.py",
    "test_lit.py",
    "test_policy.py",
    "test_policy_learning.py",
    "test_policy_normalization.py",
    "test_prompt.py",
    "test_shipped_policies.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        rel = Path(item.fspath).resolve().relative_to(TESTS_DIR).as_posix()
        if any(rel == p or (p.endswith("/") and rel.startswith(p)) for p in NUMERIC_TESTS):
            item.add_marker(pytest.mark.numeric)


CONF_DIR = REPO_ROOT / "conf"
SHARED_DIR = REPO_ROOT.parent / "shared"


@pytest.fixture(scope="session")
def conf_dir() -> Path:
    return CONF_DIR


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``last.ckpt`` of a 3-step ``experiment=tiny`` run through ``upp.train.train`` (synthetic data)."""
    from tests.hydra_utils import compose_config
    from upp.train import train

    out = tmp_path_factory.mktemp("tiny_train")
    cfg = compose_config(
        "train",
        ["experiment=tiny", "trainer.max_steps=3", "trainer.enable_progress_bar=false", "logger=csv"],
        output_dir=out,
    )
    return Path(train(cfg)["last_checkpoint"])
