import itertools
import math

import pytest
import torch
from torch import nn

from upp.lit import EMA, warmup_cosine


def test_warmup_then_cosine_schedule_values():
    opt = torch.optim.SGD([nn.Parameter(torch.zeros(1))], lr=1.0)
    sched = warmup_cosine(opt, total_steps=110, warmup_steps=10)
    lrs = []
    for _ in range(110):
        lrs.append(opt.param_groups[0]["lr"])
        opt.step()
        sched.step()
    assert lrs[0] == pytest.approx(0.1)
    assert lrs[9] == pytest.approx(1.0)
    assert lrs[10] == pytest.approx(1.0)
    assert lrs[60] == pytest.approx(0.5 * (1 + math.cos(math.pi * 0.5)))
    assert lrs[-1] < 1e-3
    assert all(a >= b for a, b in itertools.pairwise(lrs[10:]))


def test_schedule_rejects_bad_arguments():
    opt = torch.optim.SGD([nn.Parameter(torch.zeros(1))], lr=1.0)
    with pytest.raises(ValueError, match="total_steps"):
        warmup_cosine(opt, total_steps=0)
    with pytest.raises(ValueError, match="min_lr_ratio"):
        warmup_cosine(opt, total_steps=10, min_lr_ratio=2.0)


def test_ema_tracks_weights_with_warmup_decay():
    model = nn.Linear(2, 1, bias=False)
    nn.init.zeros_(model.weight)
    ema = EMA(model, max_decay=0.9)
    assert ema.decay() == pytest.approx(0.1)  # (1 + 0) / (10 + 0)
    with torch.no_grad():
        model.weight.fill_(1.0)
    ema.update(model)
    torch.testing.assert_close(ema.module.weight, torch.full((1, 2), 0.9))
    for _ in range(200):
        ema.update(model)
    assert ema.decay() == pytest.approx(0.9)
    torch.testing.assert_close(ema.module.weight, torch.ones(1, 2), atol=1e-6, rtol=0)
    assert not any(p.requires_grad for p in ema.module.parameters())
    ema.train()
    assert not ema.module.training
