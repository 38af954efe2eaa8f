"""Conditional flow matching with the linear (rectified / OT) path, and a forward Euler solver.

Convention (docs/conventions.md, Flow time; paper eq. 3-4), stated once here:
    tau = 0 is noise, tau = 1 is data;  A_tau = tau * A1 + (1 - tau) * A0;  target dA/dtau = A1 - A0;
    sampling integrates dA/dtau = v(A, tau) forward from tau = 0 to 1 with K Euler steps
    (paper K = 5), evaluating v at the left end tau_k = k / K of each step.
"""

from __future__ import annotations

import torch
from torch import Tensor

from upp.objectives.base import ModelFn, Objective, TrainingExample, check_noise

TIME_SAMPLINGS = ("uniform", "beta")


def linear_path(data: Tensor, noise: Tensor, tau: Tensor) -> Tensor:
    """``A_tau = tau * data + (1 - tau) * noise`` with tau (B,) broadcast over (B, ...)."""
    t = tau.reshape(-1, *([1] * (data.dim() - 1))).to(data.dtype)
    return t * data + (1 - t) * noise


def euler_solve(velocity_fn: ModelFn, x0: Tensor, num_steps: int) -> Tensor:
    """Integrate ``dx/dtau = velocity_fn(x, tau)`` from tau = 0 to 1 in ``num_steps`` forward Euler steps.

    The step times are built on ``x0``'s device and the loop does no host synchronisation.
    """
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    dt = 1.0 / num_steps
    taus = torch.arange(num_steps, device=x0.device, dtype=torch.float32) * dt  # (K,) left ends
    x = x0
    for k in range(num_steps):
        x = x + dt * velocity_fn(x, taus[k].expand(x.shape[0]))
    return x


class FlowMatching(Objective):
    """Flow-matching objective (velocity prediction).

    Args:
        time_sampling: "uniform" (tau ~ U[0, 1], default) or "beta" (tau ~ Beta(beta_a, beta_b);
            the default a=1, b=1.5 puts more training weight near the noise end, where the
            velocity field is hardest, as pi0 does).
        default_num_steps: Euler steps when the policy does not say (paper K = 5).
    """

    name = "flow_matching"

    def __init__(
        self,
        time_sampling: str = "uniform",
        beta_a: float = 1.0,
        beta_b: float = 1.5,
        default_num_steps: int = 5,
    ) -> None:
        super().__init__()
        if time_sampling not in TIME_SAMPLINGS:
            raise ValueError(f"time_sampling must be one of {list(TIME_SAMPLINGS)}, got {time_sampling!r}")
        if not (beta_a > 0 and beta_b > 0):
            raise ValueError(f"beta_a and beta_b must be > 0, got {beta_a}, {beta_b}")
        if default_num_steps < 1:
            raise ValueError(f"default_num_steps must be >= 1, got {default_num_steps}")
        self.time_sampling, self.beta_a, self.beta_b = time_sampling, float(beta_a), float(beta_b)
        self.default_num_steps = int(default_num_steps)

    def sample_time(self, batch_size: int, device: torch.device) -> Tensor:
        """(B,) flow times in [0, 1]."""
        if self.time_sampling == "uniform":
            return torch.rand(batch_size, device=device)
        a = torch.full((batch_size,), self.beta_a, device=device)
        return torch.distributions.Beta(a, torch.full_like(a, self.beta_b)).sample()

    def training_example(
        self, actions: Tensor, noise: Tensor | None = None, time: Tensor | None = None
    ) -> TrainingExample:
        """actions (B, T, D) = A1; noise = A0 (default N(0, I)); time = tau (B,) (default sampled)."""
        noise = check_noise(noise, actions)
        tau = self.sample_time(actions.shape[0], actions.device) if time is None else time.to(actions.device)
        if tau.shape != (actions.shape[0],):
            raise ValueError(f"tau must have shape ({actions.shape[0]},), got {tuple(tau.shape)}")
        return TrainingExample(linear_path(actions, noise, tau), tau, actions - noise, noise)

    def sample(self, model_fn: ModelFn, noise: Tensor, num_steps: int | None = None) -> Tensor:
        return euler_solve(model_fn, noise, num_steps or self.default_num_steps)

    def extra_repr(self) -> str:
        return f"time_sampling={self.time_sampling!r}, default_num_steps={self.default_num_steps}"
