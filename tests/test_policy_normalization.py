"""Min-max normalization with a range floor; statistics live in the state_dict."""

from __future__ import annotations

import pytest
import torch

from tests.models.tiny import HEIGHT, WIDTH, synthetic_batch, tiny_policy
from upp import keys
from upp.data.synthetic import SyntheticPushDataset, dataset_stats
from upp.normalize import MinMaxNormalizer, absolute_from_relative, relative_to_state


def _stats() -> dict[str, torch.Tensor]:
    return {"min": torch.tensor([0.15, -0.3, 0.008]), "max": torch.tensor([0.45, 0.3, 0.008])}


def test_maps_data_range_to_unit_interval_and_back():
    norm = MinMaxNormalizer(3, min_range=0.01, name="state")
    norm.set_stats(_stats())
    x = torch.tensor([[0.15, -0.3, 0.008], [0.45, 0.3, 0.008], [0.30, 0.0, 0.013]])
    y = norm.normalize(x)
    torch.testing.assert_close(y[:2, :2], torch.tensor([[-1.0, -1.0], [1.0, 1.0]]))
    torch.testing.assert_close(y[:2, 2], torch.zeros(2))  # a constant dim maps to 0 ...
    torch.testing.assert_close(y[2, 2], torch.tensor(1.0))  # ... on the floored range 0.01 (5 mm -> 1)
    torch.testing.assert_close(norm.unnormalize(y), x)


def test_stats_travel_in_the_state_dict():
    src = MinMaxNormalizer(3)
    src.set_stats(_stats())
    dst = MinMaxNormalizer(3)
    with pytest.raises(RuntimeError, match="not set"):
        dst.normalize(torch.zeros(1, 3))
    dst.load_state_dict(src.state_dict())
    x = torch.rand(4, 3)
    torch.testing.assert_close(dst.normalize(x), src.normalize(x))


def test_bad_stats_are_rejected():
    norm = MinMaxNormalizer(3, name="action")
    with pytest.raises(ValueError, match="shape \\(3,\\)"):
        norm.set_stats({"min": torch.zeros(2), "max": torch.ones(2)})
    with pytest.raises(ValueError, match="max >= min"):
        norm.set_stats({"min": torch.ones(3), "max": torch.zeros(3)})
    with pytest.raises(ValueError, match="finite"):
        norm.set_stats({"min": torch.zeros(3), "max": torch.tensor([1.0, float("nan"), 1.0])})
    with pytest.raises(KeyError, match="'min' and 'max'"):
        norm.set_stats({"mean": torch.zeros(3)})
    norm.set_stats({"min": torch.zeros(3), "max": torch.ones(3)})
    with pytest.raises(ValueError, match="3 features"):
        norm.normalize(torch.zeros(2, 4))


def test_relative_action_frame_round_trip_and_training_target():
    batch = synthetic_batch(3)
    now = batch[keys.STATE][:, -1]  # (B, 7) current EE pose
    rel = relative_to_state(batch[keys.ACTION], now)
    torch.testing.assert_close(rel[..., :3], batch[keys.ACTION][..., :3] - now[:, None, :3])
    torch.testing.assert_close(rel[..., 3:], batch[keys.ACTION][..., 3:])  # orientation stays absolute
    torch.testing.assert_close(absolute_from_relative(rel, now), batch[keys.ACTION])

    policy = tiny_policy(action_frame="relative")
    norm = policy.normalizers["action"]
    stats = dataset_stats(SyntheticPushDataset(16, 2, 16, HEIGHT, WIDTH))
    rel_stats = stats[keys.ACTION_RELATIVE]
    torch.testing.assert_close(norm.center, (rel_stats["min"] + rel_stats["max"]) / 2)
    # What the denoiser regresses is the relative chunk, normalized; decoding gives world poses back.
    target = policy._prepare(batch)[keys.ACTION]
    torch.testing.assert_close(target, norm.normalize(rel))
    torch.testing.assert_close(policy.decode_actions(target, batch), batch[keys.ACTION], atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="action_frame"):
        tiny_policy(action_frame="delta")
    stats.pop(keys.ACTION_RELATIVE)
    with pytest.raises(KeyError, match=keys.ACTION_RELATIVE):
        policy.set_normalization(stats)
