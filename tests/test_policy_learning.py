"""Learning tests on a two-mode toy action distribution (plain torch loop, objective + small DiT).

Every action chunk is one of two mirror-image trajectories (+ramp or -ramp, small jitter), with
no observation or goal to tell them apart: a model that regresses the mean would output ~0; a
generative model must put its samples on both modes. Both objectives must also cut their loss on
a fixed evaluation set (fixed noise and times) by at least 10x from the untrained model.
"""

from __future__ import annotations

import pytest
import torch

from tests.models.tiny import single_thread
from upp.models.dit import DiT
from upp.objectives import Diffusion, FlowMatching, Objective, masked_mse

pytestmark = pytest.mark.usefixtures("single_thread")
_ = single_thread  # the fixture is used through pytestmark

HORIZON, ACTION_DIM, OBS_DIM = 16, 7, 4
RAMP = 0.8 * torch.linspace(0.1, 1.0, HORIZON)[:, None].expand(HORIZON, ACTION_DIM)  # (T, A) mode +1


def two_mode_actions(n: int, generator: torch.Generator) -> torch.Tensor:
    sign = torch.where(torch.rand(n, generator=generator) < 0.5, 1.0, -1.0)
    return sign[:, None, None] * RAMP + 0.01 * torch.randn(n, HORIZON, ACTION_DIM, generator=generator)


def fit(objective: Objective, steps: int = 300, batch: int = 64) -> tuple[float, float, torch.Tensor]:
    """(initial eval loss, final eval loss, 256 samples) for a small DiT trained on the toy data."""
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    net = DiT(ACTION_DIM, HORIZON, obs_dim=OBS_DIM, goal_dim=0, hidden_dim=64, depth=2, num_heads=4)
    opt = torch.optim.AdamW(net.parameters(), lr=3e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)

    def model_fn(x: torch.Tensor, time: torch.Tensor) -> torch.Tensor:
        b = x.shape[0]
        return net(x, time, x.new_zeros(b, 1, OBS_DIM), x.new_zeros(b, 0))

    eval_actions = two_mode_actions(512, gen)
    eval_noise = torch.randn(eval_actions.shape, generator=gen)
    if isinstance(objective, Diffusion):
        eval_time = torch.randint(0, objective.num_train_steps, (512,), generator=gen)
    else:
        eval_time = torch.rand(512, generator=gen)
    eval_example = objective.training_example(eval_actions, eval_noise, eval_time)

    def eval_loss() -> float:
        with torch.no_grad():
            return float(masked_mse(model_fn(eval_example.noisy, eval_example.time), eval_example.target))

    before = eval_loss()
    for _ in range(steps):
        example = objective.training_example(two_mode_actions(batch, gen))
        loss = masked_mse(model_fn(example.noisy, example.time), example.target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        schedule.step()
    after = eval_loss()
    with torch.no_grad():
        samples = objective.sample(model_fn, torch.randn(256, HORIZON, ACTION_DIM, generator=gen))
    return before, after, samples


@pytest.mark.parametrize(
    "objective", [FlowMatching(), Diffusion(sampler="ddpm")], ids=["flow_matching", "diffusion"]
)
def test_fits_two_modes_and_samples_cover_both(objective: Objective):
    before, after, samples = fit(objective)
    assert after < before / 10, f"loss fell only {before / after:.1f}x ({before:.3f} -> {after:.3f})"
    # Coordinate of each sample along the mode axis: +1 / -1 on the modes, 0 at their average.
    coord = (samples * RAMP).sum((1, 2)) / RAMP.pow(2).sum()  # (N,)
    frac_positive = float((coord > 0).float().mean())
    assert 0.25 < frac_positive < 0.75, f"samples collapsed onto one mode ({frac_positive:.2f} positive)"
    near_mode = (coord.abs() - 1).abs() < 0.25
    assert float(near_mode.float().mean()) > 0.9, f"samples between the modes: |coord| = {coord.abs()}"
