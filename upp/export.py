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
        self.input_names: tuple[str, ...] = policy.input_keys

    def forward(self, *inputs: Tensor) -> Tensor:
        if len(inputs) != len(self.input_names) + 1:
            raise ValueError(f"expected inputs {[*self.input_names, 'noise']}, got {len(inputs)} tensors")
        batch = dict(zip(self.input_names, inputs[:-1], strict=True))
        sample = self.policy.sample_normalized(batch, inputs[-1])
        return self.policy.decode_actions(sample, batch)  # (B, T_pred, 7) world-frame poses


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
    names = (*policy.input_keys, "noise")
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
        "image_shape": list(policy.image_shape) if policy.image_shape is not None else None,
        **policy.describe(),
    }


def load_exported(
    path: str | Path, device: str | torch.device = "cpu"
) -> tuple[torch.jit.ScriptModule, dict]:
    """(module, metadata) of an exported sampler.

    An exported ``.pt`` is a program: ``torch.jit.load`` runs the code stored in it, which cannot be
    sandboxed. Load only files you trust, and check their sha256 (``file_sha256`` in the eval JSON
    and upp-export's output) against the one published with the model. ``path`` may also name a
    shipped policy's export (``cpu_x3.pt``, :mod:`upp.weights`; an existing path wins).
    """
    from upp.weights import resolve_policy_path

    files = {META_FILE: ""}
    with _quiet_jit():
        module = torch.jit.load(str(resolve_policy_path(path)), map_location=device, _extra_files=files)
    return module, json.loads(files[META_FILE] or "{}")


def check_parity(
    policy: Policy,
    exported: torch.jit.ScriptModule,
    batch: Mapping[str, Tensor],
    noise: Tensor,
    rtol: float = 1e-5,
) -> float:
    """Max |eager - exported| over the chunk for the same inputs; raises if it exceeds ``rtol``
    times the largest |eager| value (float32 kernels differ in the last bits between CPUs, so the
    bound scales with the output's magnitude).

    The eager reference is an eval-mode copy of ``policy`` (the caller's module is not switched).
    """
    reference = ChunkSampler(copy.deepcopy(policy).eval())
    example = _inputs(reference, batch, noise)
    with torch.no_grad():
        expected = reference(*example)
        got = exported(*example)
    err = float((expected - got).abs().max())
    bound = rtol * max(float(expected.abs().max()), 1e-30)
    if not err <= bound:
        raise AssertionError(
            f"exported sampler differs from eager by {err:.3g} > {bound:.3g} (rtol {rtol:.1g} of the output scale)"
        )
    return err


# ----------------------------------------------------------------------------- the upp-export job
def example_batch(policy: Policy, batch_size: int = 1, seed: int = 0) -> dict[str, Tensor]:
    """Random but valid inputs for ``policy``'s chunk sampler: uint8 images of its image size,
    states and object poses inside its normalization ranges, a grouping prompt's goal vector."""
    from upp.prompt import Prompt

    if policy.image_shape is None and any(k in keys.CAMERAS for k in policy.observation_keys):
        raise ValueError("the policy does not record its image_shape; cannot build example images")
    g = torch.Generator().manual_seed(seed)
    b, t = batch_size, policy.n_obs_steps
    out: dict[str, Tensor] = policy.encoder.example_raw_inputs(b, t, g)  # inputs it reads in robot units
    for k in policy.input_keys:
        if k in out:
            continue
        elif k in keys.EPISODE_START_SOURCES:  # the window's first step stands for the episode's
            out[k] = out[keys.EPISODE_START_SOURCES[k]][:, 0].clone()
        elif k in keys.CAMERAS:
            out[k] = torch.randint(0, 256, (b, t, 3, *policy.image_shape), generator=g, dtype=torch.uint8)
        elif k == keys.GOAL_IMAGE:
            out[k] = torch.randint(0, 256, (b, 3, *policy.image_shape), generator=g, dtype=torch.uint8)
        elif k == keys.GOAL:
            h, w = policy.image_shape or (240, 320)
            goal = Prompt("grouping", (0.3 * w, 0.4 * h), (0.6 * w, 0.5 * h), (w, h)).goal_vector()
            out[k] = torch.from_numpy(goal).expand(b, -1).clone()
        else:
            norm = policy.normalizer(k)  # [center - half_range, center + half_range] is the data range
            u = 2 * torch.rand((b, t, norm.center.shape[-1]), generator=g) - 1
            out[k] = norm.center.float() + norm.half_range.float() * u
    return out


def exported_chunk_fn(module: torch.jit.ScriptModule, meta: Mapping[str, Any]):
    """``(batch, noise=None) -> (B, T_pred, 7)`` over an exported sampler (``Policy.predict_chunk``'s
    signature); without ``noise`` it draws the initial noise from torch's global RNG."""
    names = [n for n in meta["inputs"] if n != "noise"]
    horizon = int(meta["output"]["shape"][1])

    def chunk(batch: Mapping[str, Tensor], noise: Tensor | None = None) -> Tensor:
        first = batch[names[0]]
        if noise is None:
            noise = torch.randn(first.shape[0], horizon, keys.ACTION_DIM, device=first.device)
        return module(*(batch[n] for n in names), noise)

    return chunk


def export_from_config(cfg: Any) -> dict[str, Any]:
    """``upp-export``: checkpoint -> one TorchScript file (+ parity check against the eager policy).

    The file holds normalization, encoders and the K-step sampler with CFG; its metadata records
    the inputs, K, the guidance scale and where the weights came from.
    """
    from upp.checkpoint import load_policy
    from upp.fileio import atomic_path, file_sha256
    from upp.weights import resolve_policy_path, shipped_name_of

    checkpoint = resolve_policy_path(cfg.checkpoint)  # a path, or a shipped policy's name
    policy, _ = load_policy(checkpoint, use_ema=cfg.use_ema)
    if cfg.get("cfg_scale") is not None:
        policy.cfg_scale = float(cfg.cfg_scale)
    if cfg.get("num_inference_steps") is not None:
        policy.num_inference_steps = int(cfg.num_inference_steps)
    shipped = shipped_name_of(checkpoint)
    if cfg.get("output"):
        out = Path(cfg.output)
    elif shipped:  # never write into the installed package: the run dir (or the current one)
        out = Path(cfg.get("paths", {}).get("output_dir") or ".") / f"{shipped}.pt"
    else:
        out = checkpoint.with_suffix(".pt")
    traced_batch = example_batch(policy, batch_size=1, seed=0)
    noise = torch.randn(1, policy.horizon, keys.ACTION_DIM, generator=torch.Generator().manual_seed(0))
    with atomic_path(out) as tmp:
        export_policy(policy, traced_batch, noise, tmp)
    exported, meta = load_exported(out)
    # Parity on other inputs and another batch size than the traced ones.
    check_batch = example_batch(policy, batch_size=2, seed=1)
    check_noise = torch.randn(2, policy.horizon, keys.ACTION_DIM, generator=torch.Generator().manual_seed(1))
    err = check_parity(policy, exported, check_batch, check_noise, rtol=float(cfg.parity_rtol))
    sha256 = file_sha256(out)
    result = {"path": str(out), "file_sha256": sha256, "parity_max_abs_err": err, **meta}
    summary = {
        "exported": str(out),
        "file_sha256": sha256,
        "parity_max_abs_err": err,
        "inputs": meta["inputs"],
    }
    print(json.dumps(summary, indent=2))
    return result
