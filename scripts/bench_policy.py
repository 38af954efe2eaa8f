"""Benchmark the policy's chunk latency and training throughput; prints one JSON object.

For each size (default: ``paper`` = ResNet34 at 240x320 + DiT 8x512/8 heads, and ``cpu`` = the
``experiment=cpu`` preset when it exists, else small CNN + DiT 6x256 at 120x160), one policy is
built from the real Hydra configs and its *one* denoiser is timed with every sampler:

    fm_k5_cfg      flow matching, Euler K=5, classifier-free guidance (2B rows per pass)
    ddim_10_cfg    DDIM, 10 steps, same guidance
    ddpm_100_cfg   DDPM, 100 steps, same guidance
    lower_bound    one encoding of the observation window (perception on B rows, observation
                   Transformer on 2B rows) + K denoiser passes on 2B rows, each timed alone;
                   ``fm_over_lower_bound`` = fm_k5_cfg / lower_bound (the sampler's overhead)
    train          forward + backward + AdamW step, samples per second

Weights are random (latency does not depend on them). Timings are medians over a few repeats
after a warm-up. Usage:

    python scripts/bench_policy.py                         # both sizes on CPU, 1 thread
    python scripts/bench_policy.py --sizes cpu --threads 2 --device cuda
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from upp import keys
from upp.objectives import Diffusion, FlowMatching
from upp.policy import Policy
from upp.prompt import Prompt

log = logging.getLogger("bench_policy")
CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
FALLBACK_SIZES = {
    "paper": [
        "model/encoder=resnet34",
        "model/denoiser=dit_paper",
        "shape.image_height=240",
        "shape.image_width=320",
    ],
    "cpu": [
        "model/encoder=small_cnn",
        "model/denoiser=dit_small",
        "shape.image_height=120",
        "shape.image_width=160",
    ],
}
TRAIN_BATCH = {"paper": 4, "cpu": 16}


def size_overrides(name: str) -> list[str]:
    """``experiment=<name>`` when that preset exists, else the built-in fallback for the size."""
    if (CONF_DIR / "experiment" / f"{name}.yaml").exists():
        return [f"experiment={name}"]
    if name not in FALLBACK_SIZES:
        raise ValueError(
            f"size must be one of {sorted(FALLBACK_SIZES)} or an experiment preset, got {name!r}"
        )
    return FALLBACK_SIZES[name]


def build(overrides: list[str]) -> tuple[Policy, dict[str, Any]]:
    from upp.structured import register

    register()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[*overrides, "model/objective=flow_matching", "model.cfg_scale=5.0"])
    # Random ImageNet-free trunk: latency does not depend on the weights, and nothing is downloaded.
    if "backbone" in cfg.model.encoder and "weights" in cfg.model.encoder.backbone:
        cfg.model.encoder.backbone.weights = None
    cfg.model.num_inference_steps = 5
    policy: Policy = instantiate(cfg.model)
    shape = {k: int(v) for k, v in cfg.shape.items()}
    return policy, shape


def fake_stats() -> dict[str, dict[str, torch.Tensor]]:
    lo = torch.tensor([0.15, -0.3, 0.0, -1.0, -1.0, -1.0, -1.0])
    hi = torch.tensor([0.45, 0.3, 0.02, 1.0, 1.0, 1.0, 1.0])
    env = {"min": torch.full((keys.ENV_STATE_DIM,), -1.0), "max": torch.full((keys.ENV_STATE_DIM,), 1.0)}
    # Chunk-relative actions (action_frame=relative, the cpu preset): offsets of a few cm.
    rel = torch.tensor([0.1, 0.1, 0.02, 1.0, 1.0, 1.0, 1.0])
    mk = lambda a, b: {"min": a, "max": b, "mean": (a + b) / 2, "std": (b - a) / 4}  # noqa: E731
    return {
        keys.STATE: mk(lo, hi),
        keys.ACTION: mk(lo, hi),
        keys.ACTION_RELATIVE: mk(-rel, rel),
        keys.ENV_STATE: mk(env["min"], env["max"]),
    }


def fake_batch(b: int, shape: dict[str, int], device: torch.device) -> dict[str, torch.Tensor]:
    t, h, w, hz = shape["n_obs_steps"], shape["image_height"], shape["image_width"], shape["horizon"]
    goal = torch.from_numpy(
        Prompt("displacement", (0.3 * w, 0.4 * h), (0.7 * w, 0.6 * h), (w, h)).goal_vector()
    )
    batch = {
        keys.IMAGE_TABLE: torch.randint(0, 256, (b, t, 3, h, w), dtype=torch.uint8),
        keys.IMAGE_WRIST: torch.randint(0, 256, (b, t, 3, h, w), dtype=torch.uint8),
        keys.STATE: torch.rand(b, t, keys.STATE_DIM),
        keys.ENV_STATE: torch.rand(b, t, keys.ENV_STATE_DIM),
        keys.GOAL: goal.expand(b, -1).clone(),
        keys.GOAL_IMAGE: torch.randint(0, 256, (b, 3, h, w), dtype=torch.uint8),
        keys.ACTION: torch.rand(b, hz, keys.ACTION_DIM),
        keys.ACTION_IS_PAD: torch.zeros(b, hz, dtype=torch.bool),
    }
    return {k: v.to(device) for k, v in batch.items()}


def _timed(fn: Callable[[], Any], device: torch.device) -> float:
    if device.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    fn()
    if device.type == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - t0


def median_times(fns: dict[str, Callable[[], Any]], rounds: int, device: torch.device) -> dict[str, float]:
    """Median wall time of each ``fn``, timed in interleaved rounds after one warm-up round, so a
    load change on a shared machine hits every measurement alike (the ratios stay meaningful)."""
    for fn in fns.values():
        fn()
    samples: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            samples[name].append(_timed(fn, device))
    return {name: statistics.median(ts) for name, ts in samples.items()}


@torch.no_grad()
def bench_latency(policy: Policy, batch: dict[str, torch.Tensor], repeats: int, device: torch.device) -> dict:
    """Chunk latencies of the three samplers on the policy's one denoiser, and the FM lower bound."""
    policy.eval()
    samplers = {
        "fm_k5_cfg": (FlowMatching().to(device), 5),
        "ddim_10_cfg": (Diffusion(sampler="ddim").to(device), 10),
        "ddpm_100_cfg": (Diffusion(sampler="ddpm").to(device), 100),
    }

    def chunk(name: str) -> Callable[[], Any]:
        def run() -> Any:
            policy.objective, policy.num_inference_steps = samplers[name]
            return policy.predict_chunk(batch)

        return run

    # The pieces of the lower bound, on exactly the tensors a chunk request builds.
    data = policy._prepare(batch)
    b = batch[keys.STATE].shape[0]
    goal2 = policy.goal_encoder.cfg_pair(data)
    features, state = policy._observation(data, goal2[:b])
    obs2 = policy.obs_encoder(torch.cat([features, features]), torch.cat([state, state]), goal2)
    x2 = torch.randn(2 * b, policy.horizon, keys.ACTION_DIM, device=device)
    t2 = torch.rand(2 * b, device=device)
    fm = median_times(
        {
            "fm_k5_cfg": chunk("fm_k5_cfg"),
            "encode": lambda: policy.make_model_fn(data),
            "denoiser_pass_2b": lambda: policy.denoiser(x2, t2, obs2, goal2),
        },
        max(5, repeats),
        device,
    )
    out: dict[str, Any] = {"fm_k5_cfg": fm["fm_k5_cfg"]}
    out["ddim_10_cfg"] = median_times({"ddim": chunk("ddim_10_cfg")}, repeats, device)["ddim"]
    ddpm = chunk("ddpm_100_cfg")  # long: no warm-up round (the denoiser is warm by now)
    out["ddpm_100_cfg"] = statistics.median(_timed(ddpm, device) for _ in range(max(1, repeats // 2)))
    policy.objective, policy.num_inference_steps = samplers["fm_k5_cfg"]
    lower = fm["encode"] + 5 * fm["denoiser_pass_2b"]
    out["lower_bound"] = {
        "encode_s": fm["encode"],
        "denoiser_pass_2b_s": fm["denoiser_pass_2b"],
        "total_s": lower,
    }
    out["fm_over_lower_bound"] = out["fm_k5_cfg"] / lower
    out["ddpm100_over_fm"] = out["ddpm_100_cfg"] / out["fm_k5_cfg"]
    out["ddim10_over_fm"] = out["ddim_10_cfg"] / out["fm_k5_cfg"]
    out["encode_over_denoiser_pass"] = fm["encode"] / fm["denoiser_pass_2b"]
    for name in samplers:
        log.info("  %s: %.4f s", name, out[name])
    return out


def bench_training(
    policy: Policy, shape: dict[str, int], batch_size: int, steps: int, device: torch.device
) -> dict[str, float]:
    policy.train()
    batch = fake_batch(batch_size, shape, device)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)

    def step() -> None:
        loss, _ = policy(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    seconds = median_times({"step": step}, steps, device)["step"]
    return {"batch_size": batch_size, "step_s": seconds, "samples_per_s": batch_size / seconds}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", nargs="+", default=["paper", "cpu"])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads on CPU")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--train-steps", type=int, default=2)
    parser.add_argument("--batch", type=int, default=1, help="rows per chunk request (B)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(message)s")
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    device = torch.device(args.device)
    result: dict[str, Any] = {
        "device": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
        "threads": args.threads,
        "torch": torch.__version__,
        "chunk_batch": args.batch,
        "cfg_scale": 5.0,
        "sizes": {},
    }
    for name in args.sizes:
        overrides = size_overrides(name)
        log.info("%s: %s", name, " ".join(overrides))
        policy, shape = build(overrides)
        policy.set_normalization(fake_stats())
        policy.to(device)
        entry: dict[str, Any] = {
            "overrides": overrides,
            "image_hw": [shape["image_height"], shape["image_width"]],
            "parameters": {
                "encoder": sum(p.numel() for p in policy.encoder.parameters()),
                "denoiser": sum(p.numel() for p in policy.denoiser.parameters()),
                "total": sum(p.numel() for p in policy.parameters()),
            },
        }
        entry.update(bench_latency(policy, fake_batch(args.batch, shape, device), args.repeats, device))
        entry["targets"] = {
            "fm_at_least_15x_faster_than_ddpm100": entry["ddpm100_over_fm"] >= 15.0,
            "fm_within_1.15x_of_lower_bound": entry["fm_over_lower_bound"] <= 1.15,
        }
        train_batch = TRAIN_BATCH.get(name, 8)
        entry["train"] = bench_training(policy, shape, train_batch, args.train_steps, device)
        log.info("  train: %.2f samples/s", entry["train"]["samples_per_s"])
        result["sizes"][name] = entry
    print(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
