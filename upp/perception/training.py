"""Train a :class:`~upp.perception.detector.BlockDetector` on a upp dataset's table frames, supervised
by the simulator's object poses (``observation.environment_state``) projected through the table
camera, and measure it in table metres on held-out episodes.

The frames come from the same memory-mapped frame cache as policy training (decoded once), the
labels from the parquet columns; episodes are split like the policy's data (a fraction held out).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from upp import keys
from upp.checkpoint import atomic_torch_save
from upp.data.cache import FrameCache
from upp.data.reader import LeRobotReader
from upp.models.detector import BlockDetector, detector_loss, detector_targets
from upp.models.table_projection import TableProjection

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DetectorData:
    """Frames (N, 3, H, W) uint8, object poses (N, MAX_OBJECTS, 4), and the train / val frame rows."""

    frames: FrameCache
    poses: np.ndarray
    train_rows: np.ndarray
    val_rows: np.ndarray


def load_detector_data(
    root: str | Path, cache_dir: str | Path, image_hw: tuple[int, int], val_fraction: float, seed: int
) -> DetectorData:
    """The table frames of ``root`` at ``image_hw`` (cached in ``cache_dir``) with their poses; a
    ``val_fraction`` of the episodes held out (at least one)."""
    if not 0.0 < val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in (0, 1), got {val_fraction!r}")
    reader = LeRobotReader(root)
    reader.validate()
    cols = reader.read_columns([keys.ENV_STATE, "episode_index"])
    poses = cols[keys.ENV_STATE].reshape(-1, keys.MAX_OBJECTS, keys.OBJECT_FEATURES).astype(np.float32)
    episode = cols["episode_index"].astype(np.int64).reshape(-1)
    episodes = np.unique(episode)
    rng = np.random.default_rng(seed)
    n_val = max(1, round(val_fraction * len(episodes)))
    if n_val >= len(episodes):
        raise ValueError(f"{root} has {len(episodes)} episodes: too few to hold {n_val} out")
    val_eps = rng.choice(episodes, size=n_val, replace=False)
    is_val = np.isin(episode, val_eps)
    frames = FrameCache.build_or_load(reader, keys.IMAGE_TABLE, *image_hw, cache_dir)
    return DetectorData(frames, poses, np.flatnonzero(~is_val), np.flatnonzero(is_val))


def batch_targets(
    poses: torch.Tensor, projection: TableProjection, grid_hw: tuple[int, int]
) -> dict[str, torch.Tensor]:
    """Detector targets for poses (B, N, 4) [x_m, y_m, theta_rad, present]."""
    uv = projection.project(poses[..., :2])
    return detector_targets(uv, poses[..., 2], poses[..., 3], grid_hw)


def _batches(rows: np.ndarray, batch_size: int, rng: np.random.Generator) -> Iterator[np.ndarray]:
    while True:
        order = rng.permutation(rows)
        for i in range(0, len(order) - batch_size + 1, batch_size):
            yield np.sort(order[i : i + batch_size])  # sorted rows: sequential memmap reads


def train_detector(
    data: DetectorData,
    projection: TableProjection,
    detector: BlockDetector,
    steps: int,
    batch_size: int = 64,
    lr: float = 2e-3,
    seed: int = 0,
    log_every: int = 100,
) -> list[dict[str, float]]:
    """AdamW with a cosine schedule (5 % warmup) for ``steps`` steps; the per-``log_every`` mean
    losses (also logged)."""
    if steps < 1 or batch_size < 1:
        raise ValueError(f"steps and batch_size must be >= 1, got {steps}, {batch_size}")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    opt = torch.optim.AdamW(detector.parameters(), lr=lr, weight_decay=1e-4)
    warmup = max(1, steps // 20)

    def schedule(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        return 0.5 * (1 + math.cos(math.pi * (step - warmup) / max(1, steps - warmup)))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, schedule)
    h, w = data.frames.shape[-2:]
    grid = (h // detector.stride, w // detector.stride)
    history: list[dict[str, float]] = []
    sums: dict[str, float] = {}
    t0 = time.monotonic()
    detector.train()
    for step, rows in enumerate(_batches(data.train_rows, batch_size, rng)):
        if step >= steps:
            break
        images = torch.from_numpy(np.ascontiguousarray(data.frames[rows]))
        targets = batch_targets(torch.from_numpy(data.poses[rows]), projection, grid)
        losses = detector_loss(detector(images), targets)
        opt.zero_grad(set_to_none=True)
        losses["total"].backward()
        opt.step()
        sched.step()
        for k, v in losses.items():
            sums[k] = sums.get(k, 0.0) + float(v.detach())
        if (step + 1) % log_every == 0 or step + 1 == steps:
            n = (step % log_every) + 1
            row = {"step": step + 1, **{k: v / n for k, v in sums.items()}}
            history.append(row)
            rate = (step + 1) * batch_size / (time.monotonic() - t0)
            log.info(
                "step %d/%d  loss %.4f (heat %.4f offset %.4f angle %.4f)  %.0f samples/s",
                step + 1,
                steps,
                row["total"],
                row["heat"],
                row["offset"],
                row["angle"],
                rate,
            )
            sums = {}
    return history


@torch.no_grad()
def evaluate_detector(
    data: DetectorData,
    projection: TableProjection,
    detector: BlockDetector,
    rows: np.ndarray,
    batch_size: int = 256,
    match_radius_m: float = 0.03,
) -> dict[str, float]:
    """Detections against the true poses on ``rows``, in table metres: each present object matched
    to the nearest unmatched detection (greedy by distance); an object with none within
    ``match_radius_m`` is missed, an unmatched detection is a false positive. Position error
    (median / mean / p90 / max over matched objects), orientation error (deg, modulo 180), recall,
    precision."""
    detector.eval()
    pos_err: list[float] = []
    ang_err: list[float] = []
    n_obj = n_det = n_match = 0
    for i in range(0, len(rows), batch_size):
        r = rows[i : i + batch_size]
        images = torch.from_numpy(np.ascontiguousarray(data.frames[r]))
        uv, theta, score = detector.decode(detector(images))
        xy = projection.back_project(uv).numpy()
        present = (score >= detector.score_threshold).numpy()
        theta = theta.numpy()
        for j, row in enumerate(r):
            gt = data.poses[row]
            gt = gt[gt[:, 3] > 0.5]
            det = np.flatnonzero(present[j])
            n_obj += len(gt)
            n_det += len(det)
            if not len(gt) or not len(det):
                continue
            d = np.linalg.norm(gt[:, None, :2] - xy[j, det][None, :, :], axis=-1)  # (G, D)
            for _ in range(min(d.shape)):
                g, k = np.unravel_index(np.argmin(d), d.shape)
                if d[g, k] > match_radius_m:
                    break
                pos_err.append(float(d[g, k]))
                diff = (theta[j, det[k]] - gt[g, 2]) % math.pi
                ang_err.append(math.degrees(min(diff, math.pi - diff)))
                n_match += 1
                d[g, :] = np.inf
                d[:, k] = np.inf
    err = np.asarray(pos_err) if pos_err else np.asarray([np.nan])
    ang = np.asarray(ang_err) if ang_err else np.asarray([np.nan])
    return {
        "frames": len(rows),
        "objects": int(n_obj),
        "recall": n_match / max(1, n_obj),
        "precision": n_match / max(1, n_det),
        "pos_err_median_mm": float(np.median(err) * 1000),
        "pos_err_mean_mm": float(np.mean(err) * 1000),
        "pos_err_p90_mm": float(np.percentile(err, 90) * 1000),
        "pos_err_max_mm": float(np.max(err) * 1000),
        "angle_err_median_deg": float(np.median(ang)),
        "angle_err_p90_deg": float(np.percentile(ang, 90)),
        "match_radius_m": match_radius_m,
    }


def save_detector(path: str | Path, detector: BlockDetector, meta: dict) -> None:
    """The detector's weights, constructor arguments and ``meta`` (data, steps, figures), atomically."""
    atomic_torch_save({"state_dict": detector.state_dict(), "config": detector.config(), "meta": meta}, path)


def load_detector(path: str | Path) -> tuple[BlockDetector, dict]:
    """A detector saved by :func:`save_detector` (a local file: nothing is downloaded) and its meta."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"detector weights {path} do not exist")
    blob = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(blob, dict) or not {"state_dict", "config"} <= set(blob):
        raise ValueError(f"{path} is not a upp detector file (needs 'state_dict' and 'config')")
    detector = BlockDetector(**blob["config"])
    detector.load_state_dict(blob["state_dict"])
    return detector, dict(blob.get("meta", {}))
