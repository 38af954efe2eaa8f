"""Flow-matching conventions (docs/conventions.md, Flow time): tau=0 noise, tau=1 data, linear path,
target A1 - A0, forward Euler over the left ends of K equal steps."""

from __future__ import annotations

import pytest
import torch

from upp.objectives import FlowMatching, euler_solve, linear_path


@pytest.mark.parametrize("num_steps", [1, 4, 5, 7])
def test_euler_integrates_a_constant_field_exactly(num_steps: int):
    x0 = torch.randn(3, 16, 7)
    c = torch.randn(1, 16, 7)
    x1 = euler_solve(lambda x, tau: c.expand_as(x), x0, num_steps)
    torch.testing.assert_close(x1, x0 + c, atol=1e-6, rtol=0)


@pytest.mark.parametrize("num_steps", [1, 5, 8])
def test_euler_evaluates_left_ends_of_equal_steps(num_steps: int):
    seen: list[torch.Tensor] = []

    def field(x: torch.Tensor, tau: torch.Tensor) -> torch.Tensor:
        seen.append(tau.clone())
        return tau[:, None, None].expand_as(x)

    x1 = euler_solve(field, torch.zeros(2, 1, 1), num_steps)
    taus = torch.stack([t[0] for t in seen])
    torch.testing.assert_close(taus, torch.arange(num_steps) / num_steps)
    assert all(t.shape == (2,) for t in seen)
    # Euler on dx/dtau = tau: sum_k (k/K)(1/K) = (K - 1) / (2K), not the exact 1/2.
    torch.testing.assert_close(x1, torch.full((2, 1, 1), (num_steps - 1) / (2 * num_steps)))


def test_euler_on_the_conditional_field_of_one_point_lands_on_it():
    """v(x, tau) = (x1 - x) / (1 - tau) is the exact flow-matching field of a point mass at x1;
    its paths are straight, so Euler reaches x1 in any number of steps."""
    target = torch.randn(4, 16, 7)
    x0 = torch.randn(4, 16, 7)
    for k in (1, 3, 5):
        x1 = euler_solve(lambda x, tau: (target - x) / (1 - tau[:, None, None]), x0, k)
        torch.testing.assert_close(x1, target, atol=1e-5, rtol=0)


def test_path_endpoints_and_target():
    data, noise = torch.randn(5, 16, 7), torch.randn(5, 16, 7)
    torch.testing.assert_close(linear_path(data, noise, torch.zeros(5)), noise)
    torch.testing.assert_close(linear_path(data, noise, torch.ones(5)), data)
    half = linear_path(data, noise, torch.full((5,), 0.5))
    torch.testing.assert_close(half, (data + noise) / 2)
    ex = FlowMatching().training_example(data, noise=noise, time=torch.tensor([0.0, 1.0, 0.25, 0.5, 0.75]))
    torch.testing.assert_close(ex.target, data - noise)
    torch.testing.assert_close(ex.noisy[0], noise[0])
    torch.testing.assert_close(ex.noisy[1], data[1])
    torch.testing.assert_close(ex.noisy[2], 0.25 * data[2] + 0.75 * noise[2])
    torch.testing.assert_close(ex.time, torch.tensor([0.0, 1.0, 0.25, 0.5, 0.75]))


@pytest.mark.parametrize(("sampling", "mean"), [("uniform", 0.5), ("beta", 1.0 / 2.5)])
def test_time_sampling_distribution(sampling: str, mean: float):
    torch.manual_seed(0)
    tau = FlowMatching(time_sampling=sampling).sample_time(20_000, torch.device("cpu"))
    assert tau.shape == (20_000,)
    assert float(tau.min()) >= 0.0 and float(tau.max()) <= 1.0
    assert abs(float(tau.mean()) - mean) < 0.01


def test_sample_uses_default_steps():
    calls = []
    FlowMatching(default_num_steps=3).sample(
        lambda x, t: calls.append(1) or torch.zeros_like(x), torch.zeros(1, 2, 2)
    )
    assert len(calls) == 3


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="time_sampling must be one of"):
        FlowMatching(time_sampling="logit")
    with pytest.raises(ValueError, match="num_steps must be >= 1"):
        euler_solve(lambda x, t: x, torch.zeros(1, 2, 2), 0)
    with pytest.raises(ValueError, match="noise must have shape"):
        FlowMatching().training_example(torch.zeros(2, 16, 7), noise=torch.zeros(2, 16, 6))
    with pytest.raises(ValueError, match="tau must have shape"):
        FlowMatching().training_example(torch.zeros(2, 16, 7), time=torch.zeros(3))
