"""DDPM training (Ho et al. 2020) with DDPM or DDIM sampling in K steps, the Diffusion Policy
baseline on the same denoiser. The schedules are written out here (a few lines) rather than
pulled from a library, so the conventions are explicit and testable:

    x_t = sqrt(abar_t) x_0 + sqrt(1 - abar_t) eps,  t in {0, ..., T-1} (t = 0 is nearly data);
    the network sees denoiser time t / T and predicts eps ("epsilon") or x_0 ("sample").

Sampling visits K timesteps with "trailing" spacing, t_k = round(T - 1 - k T / K), so the first
step starts at the noisiest level whatever K is, and ends on abar = 1 (clean). DDIM (eta = 0) is
deterministic given the initial noise; DDPM adds posterior noise at every step but the last,
with the "fixed small" posterior variance. ``clip_sample`` clips the x_0 estimate to the
normalized action range, as Diffusion Policy does.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from upp.objectives.base import ModelFn, Objective, TrainingExample, check_noise

BETA_SCHEDULES = ("squaredcos_cap_v2", "linear")
SAMPLERS = ("ddim", "ddpm")
PREDICTION_TYPES = ("epsilon", "sample")


def make_betas(schedule: str, num_steps: int) -> Tensor:
    """(T,) float64 noise schedule: cosine (Nichol & Dhariwal, betas capped at 0.999) or linear 1e-4..2e-2."""
    if schedule == "linear":
        return torch.linspace(1e-4, 2e-2, num_steps, dtype=torch.float64)
    if schedule == "squaredcos_cap_v2":

        def abar(s: float) -> float:
            return math.cos((s + 0.008) / 1.008 * math.pi / 2) ** 2

        return torch.tensor(
            [min(1 - abar((i + 1) / num_steps) / abar(i / num_steps), 0.999) for i in range(num_steps)],
            dtype=torch.float64,
        )
    raise ValueError(f"beta_schedule must be one of {list(BETA_SCHEDULES)}, got {schedule!r}")


class Diffusion(Objective):
    """DDPM objective.

    Args:
        num_train_steps: T (Diffusion Policy: 100).
        beta_schedule: "squaredcos_cap_v2" (default) or "linear".
        sampler: "ddim" or "ddpm".
        prediction_type: "epsilon" or "sample".
        clip_sample: clip the x_0 estimate to [-clip_range, clip_range] while sampling.
        default_num_steps: sampling steps when the policy does not say (None: 10 for DDIM, T for DDPM).
    """

    name = "diffusion"

    def __init__(
        self,
        num_train_steps: int = 100,
        beta_schedule: str = "squaredcos_cap_v2",
        sampler: str = "ddim",
        prediction_type: str = "epsilon",
        clip_sample: bool = True,
        clip_range: float = 1.0,
        default_num_steps: int | None = None,
    ) -> None:
        super().__init__()
        if num_train_steps < 1:
            raise ValueError(f"num_train_steps must be >= 1, got {num_train_steps}")
        if sampler not in SAMPLERS:
            raise ValueError(f"sampler must be one of {list(SAMPLERS)}, got {sampler!r}")
        if prediction_type not in PREDICTION_TYPES:
            raise ValueError(
                f"prediction_type must be one of {list(PREDICTION_TYPES)}, got {prediction_type!r}"
            )
        self.num_train_steps, self.sampler, self.prediction_type = (
            int(num_train_steps),
            sampler,
            prediction_type,
        )
        self.clip_sample, self.clip_range = bool(clip_sample), float(clip_range)
        self.default_num_steps = int(default_num_steps or (10 if sampler == "ddim" else num_train_steps))
        self._check_steps(self.default_num_steps)
        alphas_cumprod = torch.cumprod(1 - make_betas(beta_schedule, num_train_steps), dim=0)
        self.beta_schedule = beta_schedule
        # abar_t for t = 0..T-1, then abar = 1 at index T (read as t = -1: the clean end).
        self.register_buffer(
            "alphas_cumprod",
            torch.cat([alphas_cumprod, torch.ones(1, dtype=torch.float64)]).float(),
            persistent=False,
        )

    def _check_steps(self, num_steps: int) -> None:
        if not 1 <= num_steps <= self.num_train_steps:
            raise ValueError(f"sampling steps must be in [1, {self.num_train_steps}], got {num_steps}")

    def training_example(
        self, actions: Tensor, noise: Tensor | None = None, time: Tensor | None = None
    ) -> TrainingExample:
        """actions (B, T, D) = x_0; noise = eps; time = integer timesteps t (B,) in [0, T) (default uniform)."""
        noise = check_noise(noise, actions)
        b = actions.shape[0]
        if time is None:
            t = torch.randint(0, self.num_train_steps, (b,), device=actions.device)
        else:  # injected (tests): integer steps, checked on the host once
            if time.is_floating_point() or time.shape != (b,):
                raise ValueError(f"timesteps must be ({b},) integers, got {time.dtype} {tuple(time.shape)}")
            if bool((time < 0).any() | (time >= self.num_train_steps).any()):
                raise ValueError(f"timesteps must be in [0, {self.num_train_steps}), got {time.tolist()}")
            t = time.to(device=actions.device, dtype=torch.long)
        abar = self.alphas_cumprod[t].view(b, *([1] * (actions.dim() - 1)))
        noisy = abar.sqrt() * actions + (1 - abar).sqrt() * noise
        target = noise if self.prediction_type == "epsilon" else actions
        return TrainingExample(noisy, t.float() / self.num_train_steps, target, noise)

    def timesteps(self, num_steps: int, device: torch.device) -> Tensor:
        """(K,) int64 trailing timesteps, noisiest first."""
        self._check_steps(num_steps)
        k = torch.arange(num_steps, device=device, dtype=torch.float64)
        return (self.num_train_steps - 1 - k * (self.num_train_steps / num_steps)).round().long()

    def sample(
        self, model_fn: ModelFn, noise: Tensor, num_steps: int | None = None, sampler: str | None = None
    ) -> Tensor:
        """Denoise ``noise`` (B, T, D) in ``num_steps`` steps with ``sampler`` (default: the configured one)."""
        sampler = sampler or self.sampler
        if sampler not in SAMPLERS:
            raise ValueError(f"sampler must be one of {list(SAMPLERS)}, got {sampler!r}")
        k = num_steps or self.default_num_steps
        ts = self.timesteps(k, noise.device)  # (K,)
        prev = torch.cat([ts[1:], ts.new_full((1,), -1)])  # (K,) -1 -> abar = 1
        a_t, a_prev = self.alphas_cumprod[ts], self.alphas_cumprod[prev]  # (K,), (K,)
        times = ts.float() / self.num_train_steps  # (K,)
        x = noise
        for i in range(k):
            out = model_fn(x, times[i].expand(x.shape[0]))
            at, ap = a_t[i], a_prev[i]
            x0 = (x - (1 - at).sqrt() * out) / at.sqrt() if self.prediction_type == "epsilon" else out
            if self.clip_sample:
                x0 = x0.clamp(-self.clip_range, self.clip_range)
            eps = (x - at.sqrt() * x0) / (1 - at).sqrt()
            if sampler == "ddim":
                x = ap.sqrt() * x0 + (1 - ap).sqrt() * eps
            else:
                alpha = at / ap
                beta = 1 - alpha
                mean = (ap.sqrt() * beta * x0 + alpha.sqrt() * (1 - ap) * x) / (1 - at)
                std = ((1 - ap) / (1 - at) * beta).clamp_min(0).sqrt()  # 0 on the last step
                x = mean + std * torch.randn_like(x)
        return x

    def extra_repr(self) -> str:
        return (
            f"T={self.num_train_steps}, schedule={self.beta_schedule!r}, sampler={self.sampler!r}, "
            f"prediction={self.prediction_type!r}, default_num_steps={self.default_num_steps}"
        )
