"""A policy gone wild, for the motion-guard tests of every consumer (eval, the deploy runner)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
import torch


def wild_loader(load: Callable[..., Any]) -> Callable[..., Any]:
    """``load`` (a ``load_policy_file``) whose policies emit NaN on even chunk steps and a pose
    1 km outside the workspace (7 m up) on odd ones."""

    def loader(*args: Any, **kwargs: Any) -> Any:
        policy = load(*args, **kwargs)
        fn = policy.chunk_fn

        def chunk(batch: Any, noise: torch.Tensor) -> torch.Tensor:
            out = fn(batch, noise).clone()
            out[:, 0::2] = float("nan")
            out[:, 1::2, :3] = torch.tensor([1000.0, -1000.0, 7.0])
            return out

        policy.chunk_fn = chunk
        return policy

    return loader


def record_env_commands(monkeypatch: pytest.MonkeyPatch) -> list[np.ndarray]:
    """Every action PushEnv.step receives from now on (the list fills as the env runs)."""
    from upp.sim.env import PushEnv

    sent: list[np.ndarray] = []
    step = PushEnv.step

    def recording(self: Any, action: np.ndarray) -> Any:
        sent.append(np.array(action, dtype=np.float64))
        return step(self, action)

    monkeypatch.setattr(PushEnv, "step", recording)
    return sent
