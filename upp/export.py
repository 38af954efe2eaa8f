"""TorchScript export of the chunk sampler, for a 10 Hz control loop without Python policy code.

The exported module is the whole inference path of :meth:`upp.policy.Policy.predict_chunk`:
prompt-aware centre crop, normalization (statistics baked in from the checkpoint), encoders, the
K-step solver and classifier-free guidance, then unnormalization:

    exported(*inputs, noise) -> (B, T_pred, 7) actions in robot units

with ``inputs`` the raw tensors named in ``input_names`` (uint8 images ``(B, T_obs, 3, H, W)``,
state ``(B, T_obs, 7)`` in m, the goal vector ``(B, 8)`` or goal image ``(B, 3, H, W)``) and
``noise`` the initial sample ``(B, T_pred, 7)`` (pass ``torch.randn``; fixing it makes the output
deterministic for flow matching and DDIM).

It is made with ``torch.jit.trace`` of an eval-mode copy of the policy: the solver loop (K fixed
at export) and the guidance batch are unrolled into the graph, so the exported sampler has no
Python control flow and no host synchronisation. The metadata (input names and shapes, K, cfg
scale, objective) is stored in the archive as ``upp_export.json``.
"""

from __future__ import annotations

import contextlib
import copy
import json
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from upp import keys
from upp.policy import Policy

META_FILE = "upp_export.json"


@contextlib.contextmanager
def _quiet_jit() -> Iterator[None]:
    """Silence torch.jit's deprecation notices (TorchScript is still what C++ / ROS loaders read)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=FutureWarning)
        warnings.simplefilter("ignore", category=torch.jit.TracerWarning)
        yield


class ChunkSampler(nn.Module):
    """Positional-tensor wrapper of ``policy.predict_chunk`` (what gets traced)."""

    def __init__(self, policy: Policy) -> None:
        super().__init__()
        self.policy = policy
        self.input_names: tuple[str, ...] = (*policy.observation_keys, *policy.goal_keys)

    def forward(self, *inputs: Tensor) -> Tensor:
        if len(inputs) != len(self.input_names) + 1:
            raise ValueError(f"expected inputs {[*self.input_names, 'noise']}, got {len(inputs)} tensors")
        batch = dict(zip(self.input_names, inputs[:-1], strict=True))
        sample = self.policy.sample_normalized(batch, inputs[-1])
        return self.policy._normalizer(keys.ACTION).unnormalize(sample)  # (B, T_pred, 7)


def _inputs(sampler: ChunkSampler, batch: Mapping[str, Tensor], noise: Tensor) -> tuple[Tensor, ...]:
    missing = [k for k in sampler.input_names if k not in batch]
    if missing:
        raise KeyError(
            f"example batch is missing {missing}; the exported sampler takes {list(sampler.input_names)}"
        )
    return (*(batch[k] for k in sampler.input_names), noise)


def export_policy(
    policy: Policy, batch: Mapping[str, Tensor], noise: Tensor, path: str | Path | None = None
) -> torch.jit.ScriptModule:
    """Trace ``policy``'s chunk sampler on an example ``batch`` and ``noise`` (B, T_pred, 7).

    The policy itself is left untouched (an eval-mode copy is traced). Saves to ``path`` when given.
    """
    sampler = ChunkSampler(copy.deepcopy(policy).eval())
    example = _inputs(sampler, batch, noise)
    with torch.no_grad():
        sampler(*example)  # validates the inputs and the normalization stats eagerly, outside the trace
        with _quiet_jit():
            traced = torch.jit.trace(sampler, example, check_trace=False)
    if path is not None:
        meta = export_metadata(sampler.policy, example)
        with _quiet_jit():
            torch.jit.save(traced, str(path), _extra_files={META_FILE: json.dumps(meta, indent=2)})
    return traced


def export_metadata(policy: Policy, example: Sequence[Tensor]) -> dict[str, Any]:
    names = (*policy.observation_keys, *policy.goal_keys, "noise")
    return {
        "inputs": {
            n: {"shape": list(x.shape), "dtype": str(x.dtype)} for n, x in zip(names, example, strict=True)
        },
        "output": {
            "shape": [example[-1].shape[0], policy.horizon, keys.ACTION_DIM],
            "units": "EE pose m / quat",
        },
        "n_obs_steps": policy.n_obs_steps,
        "n_action_steps": policy.n_action_steps,
        **policy.describe(),
    }


def load_exported(
    path: str | Path, device: str | torch.device = "cpu"
) -> tuple[torch.jit.ScriptModule, dict]:
    """(module, metadata) of an exported sampler."""
    files = {META_FILE: ""}
    with _quiet_jit():
        module = torch.jit.load(str(path), map_location=device, _extra_files=files)
    return module, json.loads(files[META_FILE] or "{}")


def check_parity(
    policy: Policy,
    exported: torch.jit.ScriptModule,
    batch: Mapping[str, Tensor],
    noise: Tensor,
    atol: float = 1e-5,
) -> float:
    """Max |eager - exported| over the chunk for the same inputs; raises if it exceeds ``atol``.

    The eager reference is an eval-mode copy of ``policy`` (the caller's module is not switched).
    """
    reference = ChunkSampler(copy.deepcopy(policy).eval())
    example = _inputs(reference, batch, noise)
    with torch.no_grad():
        expected = reference(*example)
        got = exported(*example)
    err = float((expected - got).abs().max())
    if not err <= atol:
        raise AssertionError(f"exported sampler differs from eager by {err:.3g} > atol {atol:.1g}")
    return err
