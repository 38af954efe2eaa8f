"""DiT denoiser: shapes, adaLN-Zero init, block alternation, time embedding resolution, inputs matter."""

from __future__ import annotations

import pytest
import torch

from tests.models.tiny import randomize_
from upp.models.dit import DiT, TimestepEmbedder, modulate


def _dit(**kw) -> DiT:
    torch.manual_seed(0)
    return DiT(action_dim=7, horizon=16, obs_dim=12, goal_dim=8, hidden_dim=32, depth=4, num_heads=4, **kw)


def _inputs(b: int = 3) -> tuple[torch.Tensor, ...]:
    return torch.randn(b, 16, 7), torch.rand(b), torch.randn(b, 2, 12), torch.randn(b, 8)


def test_shape_and_adaln_zero_start():
    net = _dit()
    out = net(*_inputs())
    assert out.shape == (3, 16, 7)
    assert torch.count_nonzero(out) == 0  # adaLN-Zero: the untrained denoiser predicts exactly 0
    for block in net.blocks:
        assert torch.count_nonzero(block.adaLN_modulation[-1].weight) == 0
    assert torch.count_nonzero(net.final_layer.out[-1].weight) == 0


def test_blocks_alternate_self_and_cross_attention():
    assert [b.cross for b in _dit().blocks] == [False, True, False, True]
    with pytest.raises(ValueError, match="depth must be >= 2"):
        DiT(7, 16, 12, 8, hidden_dim=32, depth=1, num_heads=4)
    with pytest.raises(ValueError, match="divisible by num_heads"):
        DiT(7, 16, 12, 8, hidden_dim=30, depth=2, num_heads=4)


def test_every_input_changes_the_prediction():
    net = randomize_(_dit(), std=0.2)
    x, t, obs, g = _inputs()
    ref = net(x, t, obs, g)
    for i, changed in enumerate(
        [(x + 0.1, t, obs, g), (x, t + 0.05, obs, g), (x, t, obs + 0.5, g), (x, t, obs, -g)]
    ):
        assert not torch.allclose(net(*changed), ref, atol=1e-5), f"input {i} has no effect"


def test_nearby_flow_times_have_distinguishable_embeddings():
    emb = TimestepEmbedder(hidden_dim=32)  # time_scale 1000
    t = torch.tensor([0.5, 0.501, 0.0, 0.001, 0.999, 1.0])
    s = emb.sinusoidal(t)
    for a, b in ((0, 1), (2, 3), (4, 5)):
        # 1e-3 apart in flow time: the sinusoidal features differ by a sizeable fraction of their norm.
        rel = float((s[a] - s[b]).norm() / s[a].norm())
        assert rel > 0.1, f"tau {float(t[a])} vs {float(t[b])}: relative difference {rel:.4f}"
    # Without the x1000 scale the same pair would be nearly identical: the scale is what buys this.
    unscaled = TimestepEmbedder(hidden_dim=32, time_scale=1.0).sinusoidal(t[:2])
    assert float((unscaled[0] - unscaled[1]).norm() / unscaled[0].norm()) < 0.01


def test_modulate():
    x, shift, scale = torch.randn(2, 3, 4), torch.randn(2, 4), torch.randn(2, 4)
    torch.testing.assert_close(modulate(x, shift, scale), x * (1 + scale[:, None]) + shift[:, None])


def test_goal_free_denoiser_has_no_goal_mlp():
    net = DiT(7, 16, 12, 0, hidden_dim=32, depth=2, num_heads=4)
    assert net.goal_mlp is None
    assert net(torch.randn(2, 16, 7), torch.rand(2), torch.randn(2, 2, 12), torch.zeros(2, 0)).shape == (
        2,
        16,
        7,
    )
