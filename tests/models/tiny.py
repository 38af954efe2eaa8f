"""Shared helpers for the policy tests: a tiny policy, synthetic batches, weight randomization."""

from __future__ import annotations

import functools
from collections.abc import Iterator

import pytest
import torch
from torch import nn
from torch.utils.data import default_collate

from upp.camera import CameraConfig
from upp.data.synthetic import SyntheticPushDataset, dataset_stats
from upp.models.backbones import SmallCNN
from upp.models.conditioning import GoalImageConditioner, NoConditioner, PromptConditioner
from upp.models.dit import DiT
from upp.models.image_encoder import CameraEncoder
from upp.models.lowdim_encoder import LowDimEncoder
from upp.models.object_encoder import ObjectTokenEncoder
from upp.models.obs_encoder import ObservationEncoder
from upp.objectives import Diffusion, FlowMatching
from upp.policy import Policy

HEIGHT, WIDTH = 48, 64
CONDITIONERS = {"prompt": PromptConditioner, "goal_image": GoalImageConditioner, "none": NoConditioner}


@pytest.fixture
def single_thread() -> Iterator[None]:
    """One intra-op thread: on a shared 2-core machine OpenMP barriers with 2 threads can run
    small ops hundreds of times slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _flat_objects(**extra) -> ObjectTokenEncoder:
    """The cpu preset's object encoder (flat, EE and prompt-point offsets), tiny."""
    kwargs = {
        "hidden_dim": 32,
        "out_dim": 16,
        "ee_relative_scale_m": 0.1,
        "layout": "flat",
        "goal_relative": True,
    }
    return ObjectTokenEncoder(CameraConfig(), **kwargs, **extra)


def tiny_policy(
    conditioning: str = "prompt",
    objective: str = "flow_matching",
    encoder: str = "cnn",
    randomize: bool = True,
    **kwargs,
) -> Policy:
    """A few-thousand-parameter policy with stats from the synthetic dataset. ``randomize``
    replaces adaLN-Zero's zero init by random weights, so outputs depend on every input."""
    torch.manual_seed(0)
    encoders = {
        "cnn": lambda: CameraEncoder(SmallCNN((8, 16), groups=4), num_keypoints=4),
        "lowdim": lambda: LowDimEncoder(32, 16),
        "objects": lambda: ObjectTokenEncoder(
            CameraConfig(), hidden_dim=32, out_dim=16, ee_relative_scale_m=0.1
        ),
        "objects_flat": lambda: _flat_objects(),
        "objects_episode": lambda: _flat_objects(slot_order="episode"),
    }
    enc = encoders[encoder]()
    obj = FlowMatching() if objective == "flow_matching" else Diffusion(sampler="ddim")
    policy = Policy(
        enc,
        functools.partial(ObservationEncoder, dim=32, num_layers=1, num_heads=2),
        functools.partial(DiT, hidden_dim=32, depth=2, num_heads=2, mlp_ratio=2.0),
        obj,
        functools.partial(CONDITIONERS[conditioning], dropout_prob=0.1),
        **kwargs,
    )
    policy.set_normalization(dataset_stats(SyntheticPushDataset(16, 2, 16, HEIGHT, WIDTH)))
    if randomize:
        randomize_(policy)
    return policy


def randomize_(module: nn.Module, std: float = 0.3) -> nn.Module:
    """Overwrite every parameter with N(0, std^2) (so no layer is an exact zero or identity)."""
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * std)
    return module


def synthetic_batch(batch_size: int = 2, seed: int = 0) -> dict[str, torch.Tensor]:
    """A collated batch of the synthetic pushing dataset at 48 x 64."""
    ds = SyntheticPushDataset(batch_size, 2, 16, HEIGHT, WIDTH, seed=seed)
    return default_collate([ds[i] for i in range(batch_size)])
