"""DDPM/DDIM schedules and samplers against analytic oracles."""

from __future__ import annotations

import pytest
import torch

from upp.objectives import Diffusion


def test_schedule_runs_from_data_to_noise():
    d = Diffusion(num_train_steps=100)
    abar = d.alphas_cumprod
    assert abar.shape == (101,)
    assert bool((abar[1:100] < abar[:99]).all())
    assert abar[0] > 0.999 and abar[99] < 1e-3 and abar[100] == 1.0


@pytest.mark.parametrize(("k", "first", "last"), [(10, 99, 9), (100, 99, 0), (1, 99, 99), (3, 99, 32)])
def test_trailing_timesteps(k: int, first: int, last: int):
    ts = Diffusion().timesteps(k, torch.device("cpu"))
    assert ts.shape == (k,) and int(ts[0]) == first and int(ts[-1]) == last
    assert bool((ts[1:] < ts[:-1]).all())


def test_training_example_is_the_forward_process():
    d = Diffusion()
    x0, eps = torch.randn(3, 16, 7), torch.randn(3, 16, 7)
    t = torch.tensor([0, 50, 99])
    ex = d.training_example(x0, noise=eps, time=t)
    abar = d.alphas_cumprod[t][:, None, None]
    torch.testing.assert_close(ex.noisy, abar.sqrt() * x0 + (1 - abar).sqrt() * eps)
    torch.testing.assert_close(ex.target, eps)
    torch.testing.assert_close(ex.time, t.float() / 100)
    torch.testing.assert_close(Diffusion(prediction_type="sample").training_example(x0, eps, t).target, x0)


def _oracle_eps(d: Diffusion, x0: torch.Tensor):
    """The exact noise prediction for a point mass at x0."""

    def model_fn(x: torch.Tensor, time: torch.Tensor) -> torch.Tensor:
        t = (time * d.num_train_steps).round().long()
        abar = d.alphas_cumprod[t][:, None, None]
        return (x - abar.sqrt() * x0) / (1 - abar).sqrt()

    return model_fn


@pytest.mark.parametrize(("sampler", "k"), [("ddim", 10), ("ddim", 3), ("ddpm", 100), ("ddpm", 10)])
def test_samplers_recover_a_point_mass_from_the_exact_noise_predictor(sampler: str, k: int):
    d = Diffusion(sampler=sampler)
    x0 = torch.rand(2, 16, 7) * 1.6 - 0.8
    out = d.sample(_oracle_eps(d, x0), torch.randn(2, 16, 7), num_steps=k)
    torch.testing.assert_close(out, x0, atol=1e-4, rtol=0)


def test_sample_prediction_recovers_the_predicted_data():
    d = Diffusion(prediction_type="sample", sampler="ddim")
    x0 = torch.rand(2, 16, 7) - 0.5
    torch.testing.assert_close(d.sample(lambda x, t: x0, torch.randn(2, 16, 7), 5), x0, atol=1e-5, rtol=0)


def test_ddim_is_deterministic_and_ddpm_is_not():
    noise = torch.randn(2, 16, 7)
    fn = lambda x, t: 0.1 * x  # noqa: E731
    ddim = Diffusion(sampler="ddim")
    torch.testing.assert_close(ddim.sample(fn, noise), ddim.sample(fn, noise))
    ddpm = Diffusion(sampler="ddpm")
    assert not torch.allclose(ddpm.sample(fn, noise, 10), ddpm.sample(fn, noise, 10))


def test_default_steps_and_errors():
    assert Diffusion(sampler="ddim").default_num_steps == 10
    assert Diffusion(sampler="ddpm").default_num_steps == 100
    with pytest.raises(ValueError, match="sampler must be one of"):
        Diffusion(sampler="euler")
    with pytest.raises(ValueError, match="sampling steps must be in"):
        Diffusion().timesteps(101, torch.device("cpu"))
    with pytest.raises(ValueError, match="beta_schedule must be one of"):
        Diffusion(beta_schedule="sigmoid")
    with pytest.raises(ValueError, match="integers"):
        Diffusion().training_example(torch.zeros(2, 16, 7), time=torch.tensor([0.5, 0.2]))
    with pytest.raises(ValueError, match="must be in \\[0, 100\\)"):
        Diffusion().training_example(torch.zeros(2, 16, 7), time=torch.tensor([0, 100]))
