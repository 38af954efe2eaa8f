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
CONF_DIR = REPO_ROOT / "conf"
SHARED_DIR = REPO_ROOT.parent / "shared"


@pytest.fixture(scope="session")
def conf_dir() -> Path:
    return CONF_DIR
