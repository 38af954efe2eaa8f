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


def test_an_episode_ordered_policy_exports_with_its_start_poses_as_an_input(tmp_path):
    """slot_order='episode': the episode's first poses are one more input of the exported sampler
    (after the goal), the loaded file hands them to the controller as an episode key, not a window
    key, and the exported chunks match the eager policy's."""
    from upp.export import example_batch
    from upp.runtime.loading import load_policy_file

    policy = tiny_policy(encoder="objects_episode", image_shape=(48, 64)).eval()  # the env's render size
    assert policy.episode_keys == (keys.ENV_STATE_START,)
    batch = example_batch(policy, batch_size=1, seed=0)
    noise = torch.randn(1, policy.horizon, 7, generator=torch.Generator().manual_seed(0))
    path = tmp_path / "p.pt"
    export_policy(policy, batch, noise, path)
    exported, meta = load_exported(path)
    assert list(meta["inputs"])[-2:] == [keys.ENV_STATE_START, "noise"]
    other = example_batch(policy, batch_size=2, seed=1)
    other[keys.ENV_STATE_START] = other[keys.ENV_STATE_START].flip(0)  # not the window's first step
    noise2 = torch.randn(2, policy.horizon, 7, generator=torch.Generator().manual_seed(1))
    check_parity(policy, exported, other, noise2)
    names = [n for n in meta["inputs"] if n != "noise"]
    flipped = exported(*(other[n] for n in names), noise2)
    other[keys.ENV_STATE_START] = other[keys.ENV_STATE_START].flip(0)
    assert not torch.allclose(flipped, exported(*(other[n] for n in names), noise2))  # it reads them
    loaded = load_policy_file(path)
    assert loaded.episode_keys == (keys.ENV_STATE_START,)
    assert keys.ENV_STATE_START not in loaded.observation_keys
