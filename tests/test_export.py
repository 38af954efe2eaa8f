"""TorchScript export of the chunk sampler: eager-vs-exported parity within 1e-5 of the output scale."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from tests.models.tiny import single_thread, synthetic_batch, tiny_policy
from upp import keys
from upp.export import check_parity, export_policy, load_exported

pytestmark = pytest.mark.usefixtures("single_thread")
_ = single_thread


@pytest.mark.parametrize(
    ("conditioning", "objective", "crop", "extra"),
    [
        ("prompt", "flow_matching", 0.9, {}),
        ("goal_image", "flow_matching", None, {}),
        ("prompt", "diffusion", None, {}),
        ("prompt", "flow_matching", None, {"encoder": "objects", "action_frame": "relative"}),
        ("prompt", "flow_matching", None, {"encoder": "objects_flat", "action_frame": "relative"}),
        ("prompt", "flow_matching", None, {"encoder": "objects_flat", "action_frame": "task"}),
    ],
)
def test_exported_sampler_matches_eager(
    conditioning: str, objective: str, crop: float | None, extra: dict, tmp_path: Path
):
    policy = tiny_policy(conditioning, objective, crop_ratio=crop, cfg_scale=5.0, **extra).train()
    batch, noise = synthetic_batch(2), torch.randn(2, 16, 7)
    path = tmp_path / "sampler.pt"
    export_policy(policy, batch, noise, path)
    assert policy.training  # the caller's module is not switched to eval
    exported, meta = load_exported(path)
    assert meta["inputs"][keys.STATE]["shape"] == [2, 2, 7] and meta["conditioning"] == conditioning
    assert meta["num_inference_steps"] == policy.num_inference_steps
    check_parity(policy, exported, batch, noise, rtol=1e-5)
    # Other inputs and another batch size than the traced ones.
    other, other_noise = synthetic_batch(3, seed=11), torch.randn(3, 16, 7)
    check_parity(policy, exported, other, other_noise, rtol=1e-5)
    # Non-trivial: the output depends on the goal and on the noise.
    eager = policy.eval().predict_chunk(other, other_noise)
    assert not torch.allclose(eager, policy.predict_chunk(other, torch.randn(3, 16, 7)))


def test_parity_check_fails_loudly_on_a_different_model():
    policy = tiny_policy()
    batch, noise = synthetic_batch(2), torch.randn(2, 16, 7)
    exported = export_policy(policy, batch, noise)
    with torch.no_grad():
        for p in policy.denoiser.final_layer.parameters():
            p.add_(0.5)
    with pytest.raises(AssertionError, match="differs from eager"):
        check_parity(policy, exported, batch, noise)


def test_export_names_missing_inputs():
    policy = tiny_policy("goal_image")
    batch = {k: v for k, v in synthetic_batch(2).items() if k != keys.GOAL_IMAGE}
    with pytest.raises(KeyError, match=keys.GOAL_IMAGE):
        export_policy(policy, batch, torch.randn(2, 16, 7))
