"""Goal conditioners: null goals, CFG pairs, and the training-time null-goal dropout rate."""

from __future__ import annotations

import pytest
import torch

from tests.numeric import assert_close_f32
from upp import keys
from upp.models.backbones import SmallCNN
from upp.models.conditioning import GoalImageConditioner, NoConditioner, PromptConditioner
from upp.models.image_encoder import ImageEncoder
from upp.prompt import null_goal

NULL = torch.from_numpy(null_goal())


def _goals(b: int) -> torch.Tensor:
    g = torch.zeros(b, 8)
    g[:, 1] = 1.0
    g[:, 4:] = torch.rand(b, 4)
    return g


def test_dropout_rate_is_close_to_p():
    torch.manual_seed(0)
    cond = PromptConditioner(dropout_prob=0.1).train()
    goal = _goals(20_000)
    out = cond({keys.GOAL: goal})
    dropped = (out == NULL).all(dim=1)
    kept = (out == goal).all(dim=1)
    assert bool((dropped | kept).all())  # each row is either its goal or the null goal
    assert abs(float(dropped.float().mean()) - 0.1) < 0.01  # 20k rows: std 0.002


def test_no_dropout_in_eval_and_force_drop_is_exact():
    cond = PromptConditioner(dropout_prob=0.5)
    goal = _goals(64)
    torch.testing.assert_close(cond.eval()({keys.GOAL: goal}), goal)
    force = torch.tensor([True, False] * 32)
    out = cond.train()({keys.GOAL: goal}, force_drop=force)
    torch.testing.assert_close(out[force], NULL.expand(32, 8))
    torch.testing.assert_close(out[~force], goal[~force])
    with pytest.raises(ValueError, match="force_drop must have shape"):
        cond({keys.GOAL: goal}, force_drop=force[:3])


def test_prompt_cfg_pair_is_goal_then_null():
    goal = _goals(3)
    pair = PromptConditioner()({keys.GOAL: goal}), PromptConditioner().cfg_pair({keys.GOAL: goal})
    torch.testing.assert_close(pair[1], torch.cat([goal, NULL.expand(3, 8)]))
    with pytest.raises(ValueError, match="must be \\(B, 8\\)"):
        PromptConditioner()({keys.GOAL: goal[:, :6]})


def test_goal_image_null_is_the_all_zero_image():
    torch.manual_seed(0)
    enc = ImageEncoder(SmallCNN((8, 16), groups=4), num_keypoints=4)
    cond = GoalImageConditioner(image_encoder=enc).eval()
    images = torch.randint(0, 255, (3, 3, 32, 48), dtype=torch.uint8)
    zero_feat = enc(torch.zeros(1, 3, 32, 48, dtype=torch.uint8))
    pair = cond.cfg_pair({keys.GOAL_IMAGE: images})
    # One batch of 6 against batches of 3 and 1: other kernel paths, relative tolerance.
    assert_close_f32(pair[:3], enc(images))
    assert_close_f32(pair[3:], zero_feat.expand(3, -1))
    forced = cond({keys.GOAL_IMAGE: images}, force_drop=torch.tensor([True, False, True]))
    torch.testing.assert_close(forced[0], zero_feat[0])
    torch.testing.assert_close(forced[1], enc(images[1:2])[0])
    assert not any(p is q for p in cond.parameters() for q in enc.parameters())  # shared, not re-owned
    with pytest.raises(ValueError, match="encodes the goal"):
        GoalImageConditioner(image_encoder=None)


def test_no_conditioner_is_empty():
    cond = NoConditioner()
    assert cond.dim == 0 and cond({keys.STATE: torch.zeros(4, 2, 7)}).shape == (4, 0)
    with pytest.raises(RuntimeError, match="no goal to guide"):
        cond.cfg_pair({})
