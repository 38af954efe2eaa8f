"""Prompt-aware crop: the prompt keeps pointing at the same scene pixels after any crop."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from upp import keys
from upp.models.crop import PromptAwareCrop, crop_goal_vector
from upp.prompt import Prompt, null_goal

H, W = 48, 64


@pytest.mark.parametrize("task", ["displacement", "grouping", "singulation"])
def test_goal_vector_matches_prompt_cropped(task: str):
    prompt = Prompt(task, (20.0, 30.0), (50.0, 10.0), (W, H))
    top, left, ch, cw = 5, 7, 40, 50
    got = crop_goal_vector(
        torch.from_numpy(prompt.goal_vector())[None],
        torch.tensor([top]),
        torch.tensor([left]),
        (H, W),
        (ch, cw),
    )
    expected = prompt.cropped(left, top, cw, ch).goal_vector()
    np.testing.assert_allclose(got[0].numpy(), expected, atol=1e-6)


def test_null_goal_stays_null():
    g = torch.from_numpy(null_goal())[None]
    out = crop_goal_vector(g, torch.tensor([3]), torch.tensor([4]), (H, W), (40, 50))
    torch.testing.assert_close(out, g)


def _marked_batch(b: int, u1_px: list[tuple[int, int]]) -> dict[str, torch.Tensor]:
    table = torch.zeros(b, 2, 3, H, W, dtype=torch.uint8)
    goals = []
    for i, (x, y) in enumerate(u1_px):
        table[i, :, :, y, x] = 255  # a single white pixel where u1 was clicked
        goals.append(Prompt("displacement", (x + 0.5, y + 0.5), (10.0, 10.0), (W, H)).goal_vector())
    return {
        keys.IMAGE_TABLE: table,
        keys.IMAGE_WRIST: torch.zeros_like(table),
        keys.GOAL_IMAGE: table[:, -1].clone(),
        keys.GOAL: torch.from_numpy(np.stack(goals)),
    }


@pytest.mark.parametrize("training", [True, False])
def test_crop_moves_the_prompt_with_the_pixels(training: bool):
    torch.manual_seed(0)
    crop = PromptAwareCrop(0.8).train(training)
    u1 = [(32, 24), (30, 20), (35, 26), (28, 22)] * 4  # near the centre: inside every crop
    batch = _marked_batch(len(u1), u1)
    before = {k: v.clone() for k, v in batch.items()}
    out = crop(batch)
    ch, cw = crop.crop_size(H, W)
    assert out[keys.IMAGE_TABLE].shape[-2:] == (ch, cw) and out[keys.GOAL_IMAGE].shape[-2:] == (ch, cw)
    for i in range(len(u1)):
        x = int(out[keys.GOAL][i, 4] * cw)  # the prompt pixel on the crop
        y = int(out[keys.GOAL][i, 5] * ch)
        assert out[keys.IMAGE_TABLE][i, 0, 0, y, x] == 255, f"sample {i}: prompt left its pixel"
        assert out[keys.GOAL_IMAGE][i, 0, y, x] == 255  # the goal image shares the table's window
    offsets = {tuple(torch.nonzero(out[keys.IMAGE_TABLE][i, 0, 0])[0].tolist()) for i in range(4)}
    assert (len(offsets) > 1) if training else True
    for k in before:  # the caller's batch is untouched
        torch.testing.assert_close(batch[k], before[k])


def test_eval_crop_is_the_centre_window():
    img = torch.arange(H * W, dtype=torch.int32).reshape(1, 1, 1, H, W).expand(2, 2, 3, H, W)
    out = PromptAwareCrop(0.5).eval()({keys.IMAGE_TABLE: img, keys.IMAGE_WRIST: img})
    torch.testing.assert_close(out[keys.IMAGE_TABLE], img[..., 12:36, 16:48])


def test_bad_ratio():
    with pytest.raises(ValueError, match="crop ratio must be in"):
        PromptAwareCrop(1.5)
