"""Float32 tolerances that hold on any CPU.

Two float32 computations of the same quantity by different kernel paths (a batch of 2B against a
batch of B, eager against TorchScript, AVX2 against AVX-512/AMX or ARM) differ in the last bits,
and a network amplifies that to ~1e-6..1e-5 of the magnitudes it handles. So comparisons between
different computations use a tolerance relative to the magnitude of their operands, a few hundred
float32 epsilons of it; exact equality is kept only where the computation is bit-identical by
construction (the same call on the same inputs). The numeric tests carry the ``numeric`` marker,
and CI runs them with ``ATEN_CPU_CAPABILITY=default`` and ``=avx2`` besides the native kernels.
"""

from __future__ import annotations

import torch

EPS32 = torch.finfo(torch.float32).eps
REL_TOL = 1e-4
"""Relative tolerance of a cross-path comparison: ~840 float32 epsilons of the operands' scale."""


def scale_of(*operands: torch.Tensor) -> float:
    """The largest magnitude among ``operands`` (at least 1e-30, so a tolerance is never 0)."""
    return max(max(float(t.detach().abs().max()) for t in operands), 1e-30)


def assert_close_f32(
    actual: torch.Tensor, expected: torch.Tensor, *operands: torch.Tensor, rel: float = REL_TOL
) -> None:
    """``actual`` equals ``expected`` within ``rel`` times the scale of ``expected`` and of any
    further ``operands`` the expected value was combined from (e.g. both terms of a CFG sum)."""
    atol = rel * scale_of(expected, *operands)
    torch.testing.assert_close(actual, expected, atol=atol, rtol=0)
