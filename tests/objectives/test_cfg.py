"""Classifier-free guidance: v = gamma v(g) + (1 - gamma) v(null), one batched call; masked loss."""

from __future__ import annotations

import pytest
import torch

from upp.objectives import combine_guidance, guided_model_fn, masked_mse


def test_guidance_scale_endpoints_and_extrapolation():
    cond, null = torch.randn(3, 16, 7), torch.randn(3, 16, 7)
    torch.testing.assert_close(combine_guidance(cond, null, 1.0), cond, atol=0, rtol=0)
    torch.testing.assert_close(combine_guidance(cond, null, 0.0), null, atol=0, rtol=0)
    torch.testing.assert_close(combine_guidance(cond, null, 5.0), 5 * cond - 4 * null)


def test_guided_fn_makes_one_call_on_2b_rows_cond_first():
    calls: list[tuple[torch.Size, torch.Tensor]] = []

    def paired(x: torch.Tensor, time: torch.Tensor) -> torch.Tensor:
        calls.append((x.shape, time.clone()))
        b = x.shape[0] // 2
        return torch.cat([torch.full_like(x[:b], 2.0), torch.full_like(x[b:], 1.0)])  # cond = 2, null = 1

    out = guided_model_fn(paired, 3.0)(torch.zeros(4, 16, 7), torch.full((4,), 0.2))
    assert len(calls) == 1 and calls[0][0] == (8, 16, 7)
    torch.testing.assert_close(calls[0][1], torch.full((8,), 0.2))
    torch.testing.assert_close(out, torch.full((4, 16, 7), 3 * 2.0 - 2 * 1.0))


def test_masked_mse_ignores_padded_steps():
    pred, target = torch.zeros(2, 4, 3), torch.ones(2, 4, 3)
    target[:, 2:] = 100.0  # garbage where padded
    pad = torch.tensor([[False, False, True, True]] * 2)
    assert float(masked_mse(pred, target, pad)) == pytest.approx(1.0)
    assert float(masked_mse(pred, torch.ones(2, 4, 3))) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="is_pad must be"):
        masked_mse(pred, target, pad[:, :3])
