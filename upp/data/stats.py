"""Feature statistics in LeRobot's layout: per episode, and aggregated over episodes.

Each feature gets ``min, max, mean, std, count, q01, q10, q50, q90, q99`` (numpy arrays):
vectors per dimension, shape ``(D,)``; cameras per channel, shape ``(3, 1, 1)``, on pixel values
scaled to [0, 1]; ``count`` has shape ``(1,)``. As in LeRobot, image statistics of an episode use up
to ~100 evenly spaced frames, spatially subsampled to about 150 px, and aggregated quantiles are the
count-weighted means of the episodes' quantiles (min/max/mean/std aggregate exactly).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from upp.data.layout import QUANTILES

Stats = dict[str, np.ndarray]


def vector_stats(x: np.ndarray) -> Stats:
    """Statistics of ``x`` (T, D) (or (T,)) over time, per dimension."""
    x = np.asarray(x)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"vector stats need a non-empty (T, D) array, got shape {x.shape}")
    xf = x.astype(np.float64)
    out: Stats = {
        "min": x.min(axis=0),
        "max": x.max(axis=0),
        "mean": xf.mean(axis=0),
        "std": xf.std(axis=0),
        "count": np.array([x.shape[0]], dtype=np.int64),
    }
    qs = np.quantile(xf, list(QUANTILES.values()), axis=0)  # (5, D)
    for name, q in zip(QUANTILES, qs, strict=True):
        out[name] = q
    return out


def _sample_indices(n: int) -> np.ndarray:
    """LeRobot's frame sampling for image stats: all frames up to 100, then ~n**0.75 (<= 10000)."""
    k = n if n < 100 else max(100, min(int(n**0.75), 10_000))
    return np.round(np.linspace(0, n - 1, k)).astype(int)


def image_stats(frames: np.ndarray) -> Stats:
    """Per-channel statistics of ``frames`` (T, H, W, 3) uint8 on [0, 1], each of shape (3, 1, 1)."""
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"image stats need (T, H, W, 3) uint8 frames, got {frames.shape} {frames.dtype}")
    idx = _sample_indices(frames.shape[0])
    h, w = frames.shape[1:3]
    step = max(1, max(h, w) // 150) if max(h, w) >= 300 else 1
    sample = frames[idx, ::step, ::step, :].reshape(-1, 3)  # (N, 3) uint8
    # Exact quantiles of uint8 data from per-channel histograms (cheap for millions of pixels).
    out: Stats = {k: np.zeros((3, 1, 1)) for k in ("min", "max", "mean", "std", *QUANTILES)}
    for c in range(3):
        hist = np.bincount(sample[:, c], minlength=256).astype(np.float64)
        values = np.arange(256, dtype=np.float64)
        n = hist.sum()
        mean = (hist * values).sum() / n
        out["mean"][c] = mean / 255.0
        out["std"][c] = np.sqrt((hist * (values - mean) ** 2).sum() / n) / 255.0
        nz = np.nonzero(hist)[0]
        out["min"][c], out["max"][c] = nz[0] / 255.0, nz[-1] / 255.0
        cdf = np.cumsum(hist)
        for name, q in QUANTILES.items():
            out[name][c] = np.searchsorted(cdf, q * n) / 255.0
    out["count"] = np.array([len(idx)], dtype=np.int64)
    return out


def aggregate(stats_list: Sequence[Mapping[str, Stats]]) -> dict[str, Stats]:
    """Combine per-episode (or per-dataset) statistics: exact min/max/mean/std (parallel variance),
    count-weighted quantiles. Features missing from some entries aggregate over the others."""
    keys = sorted({k for s in stats_list for k in s})
    out: dict[str, Stats] = {}
    for key in keys:
        parts = [s[key] for s in stats_list if key in s]
        counts = np.stack([np.asarray(p["count"], dtype=np.float64) for p in parts])  # (E, 1)
        means = np.stack([np.asarray(p["mean"], dtype=np.float64) for p in parts])
        var = np.stack([np.asarray(p["std"], dtype=np.float64) ** 2 for p in parts])
        w = counts.reshape((len(parts),) + (1,) * (means.ndim - 1))
        total = counts.sum(axis=0)  # (1,), broadcasts against (D,) and (3, 1, 1)
        mean = (means * w).sum(axis=0) / total
        variance = ((var + (means - mean) ** 2) * w).sum(axis=0) / total
        agg: Stats = {
            "min": np.min(np.stack([np.asarray(p["min"]) for p in parts]), axis=0),
            "max": np.max(np.stack([np.asarray(p["max"]) for p in parts]), axis=0),
            "mean": mean,
            "std": np.sqrt(variance),
            "count": total.astype(np.int64),
        }
        for name in QUANTILES:
            if all(name in p for p in parts):
                q = np.stack([np.asarray(p[name], dtype=np.float64) for p in parts])
                agg[name] = (q * w).sum(axis=0) / total
        out[key] = agg
    return out


def to_json(stats: Mapping[str, Stats]) -> dict:
    """Nested lists, as in meta/stats.json."""
    return {k: {name: np.asarray(v).tolist() for name, v in s.items()} for k, s in stats.items()}


def from_json(obj: Mapping[str, Mapping[str, list]]) -> dict[str, Stats]:
    return {k: {name: np.asarray(v) for name, v in s.items()} for k, s in obj.items()}
