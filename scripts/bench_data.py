"""Benchmark the data path; prints one JSON object.

- ``write``: LeRobotWriter throughput (frames/s through ``add_episode``: two cameras encoded, stats,
  atomic commit), and bytes per frame on disk;
- ``codec``: libsvtav1 vs h264 on the same frames (encode and decode frames/s, PSNR, bytes/frame);
  h264 both at LeRobot's crf 30 and at crf 20, about AV1's quality at crf 30;
- ``cache``: decoding the dataset once into the frame cache (frames/s per camera);
- ``reader``: samples/s of the cached window reader at 240x320 (T_obs=2, T_pred=16, batch 32;
  ``--reader-hw`` and ``--batch-size`` change them, e.g. ``--reader-hw 96 128 --batch-size 64`` for
  the cpu preset), in the main process (0 workers) and for each count of ``--workers`` DataLoader
  workers (default 1; target >= 2000 samples/s with one). The consumer reads one byte of every 4 kB page of each image
  (as a copy to the GPU or a model would), so the cost of mapping the pages counts. Each figure
  comes with the load average over its run, since other jobs share the CPUs.

Frames come from the MuJoCo PushEnv (a sweeping end-effector in sampled scenes) so that video sizes
are realistic; ``--source synthetic`` uses drifting stripes instead. ``--only reader --dataset PATH``
times only the reader, on an existing dataset (e.g. one kept with ``--keep``).

    python scripts/bench_data.py [--episodes 12] [--length 80] [--workers 1 2] [--source sim]
    python scripts/bench_data.py --only reader --dataset outputs/bench_ds --workers 1 2 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch

from upp import keys
from upp.data.cache import FrameCache
from upp.data.datamodule import PushDataModule
from upp.data.episode import Episode, push_features
from upp.data.reader import LeRobotReader
from upp.data.video import VideoOptions, decode_video, encode_video
from upp.data.writer import LeRobotWriter
from upp.prompt import TASKS, Prompt

H, W = 240, 320


def sim_episode(seed: int, length: int) -> Episode:
    """A real rendered episode: the EE sweeps a line across the table from its start pose."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from upp.sim.env import PushEnv

    env = PushEnv()
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    heading = rng.uniform(-np.pi, np.pi)
    step = 0.01 * np.array([np.cos(heading), np.sin(heading)])
    table, wrist, state, action, env_state = [], [], [], [], []
    for _ in range(length):
        a = obs[keys.STATE].copy()
        a[:2] += step
        table.append(obs[keys.IMAGE_TABLE])
        wrist.append(obs[keys.IMAGE_WRIST])
        state.append(obs[keys.STATE])
        action.append(a)
        poses = np.asarray(info["object_poses"], dtype=np.float32).reshape(-1, 3)[: keys.MAX_OBJECTS]
        es = np.zeros((keys.MAX_OBJECTS, 4), np.float32)
        es[: len(poses), :3], es[: len(poses), 3] = poses, 1.0
        env_state.append(es.reshape(-1))
        obs, _, _, _, info = env.step(a)
    env.close()
    return Episode.push(
        info["prompt"],
        table=np.stack(table),
        wrist=np.stack(wrist),
        state=np.stack(state),
        action=np.stack(action),
        env_state=np.stack(env_state),
        scene_seed=seed,
    )


def synthetic_episode(seed: int, length: int) -> Episode:
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    frames = np.stack(
        [
            np.repeat((128 + 80 * np.sin((xx + 3 * i + 7 * seed) / 9 + yy / 13))[..., None], 3, axis=-1)
            for i in range(length)
        ]
    ).astype(np.uint8)
    state = np.zeros((length, 7), np.float32)
    state[:, 3] = 1.0
    state[:, 0] = np.linspace(0.2, 0.4, length)
    prompt = Prompt(TASKS[seed % 3], (100.0, 80.0), (200.0, 150.0), (W, H))
    return Episode.push(
        prompt,
        table=frames,
        wrist=frames[:, ::-1].copy(),
        state=state,
        action=state,
        env_state=np.zeros((length, keys.ENV_STATE_DIM), np.float32),
        scene_seed=seed,
    )


def psnr_db(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(((a.astype(np.float64) - b) ** 2).mean())
    return 10 * np.log10(255.0**2 / max(mse, 1e-12))


def bench_codecs(frames: np.ndarray, tmp: Path) -> dict:
    """libsvtav1 at the default crf 30 against h264 at the same crf (LeRobot's setting) and at
    crf 20 (about the PSNR of AV1 at crf 30)."""
    out = {}
    for codec, crf in (("libsvtav1", 30), ("h264", 30), ("h264", 20)):
        path = tmp / f"{codec}-{crf}.mp4"
        t0 = time.perf_counter()
        encode_video(frames, path, keys.FPS, VideoOptions(codec=codec, crf=crf))
        t_enc = time.perf_counter() - t0
        t0 = time.perf_counter()
        decoded = np.stack(list(decode_video(path, 0.0, len(frames), keys.FPS)))
        t_dec = time.perf_counter() - t0
        out[f"{codec}_crf{crf}"] = {
            "encode_fps": round(len(frames) / t_enc, 1),
            "decode_fps": round(len(frames) / t_dec, 1),
            "psnr_db": round(psnr_db(decoded, frames), 2),
            "bytes_per_frame": round(path.stat().st_size / len(frames)),
        }
    return out


IMAGE_KEYS = (*keys.CAMERAS, keys.GOAL_IMAGE)
PAGE_BYTES = 4096


def consume(batch: dict[str, torch.Tensor]) -> int:
    """Reads one byte per page of every image (mapping each page, as any real consumer must);
    returns the batch size."""
    for key in IMAGE_KEYS:
        batch[key].view(-1)[::PAGE_BYTES].sum()
    return batch[keys.ACTION].shape[0]


def process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux ``/proc``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def batches_forever(loader: torch.utils.data.DataLoader) -> Iterator[dict[str, torch.Tensor]]:
    """The loader's batches, epoch after epoch."""
    while True:
        yield from loader


def bench_reader(
    root: Path,
    cache_root: Path,
    workers: int,
    batches: int,
    hw: tuple[int, int] = (H, W),
    batch_size: int = 32,
) -> dict:
    """Samples/s through ``PushDataModule.train_dataloader`` (persistent workers, a new epoch every
    30 batches of the default dataset), and the CPU time per batch of the main process (all its
    threads) and of the workers together: on a loaded machine the wall-clock rate says what the
    scheduler gave, the CPU times what the reader costs (free cores would give about
    ``batch_size / max(main, workers / n_workers)``)."""
    dm = PushDataModule(
        root,
        val_fraction=0.0,
        batch_size=batch_size,
        num_workers=workers,
        n_obs_steps=2,
        horizon=16,
        image_height=hw[0],
        image_width=hw[1],
        cache_root=cache_root,
    )
    dm.setup("fit")
    loader = dm.train_dataloader()
    stream = batches_forever(loader)
    for _ in range(5):  # warm up (worker start, page cache)
        next(stream)
    # The worker processes of the persistent iterator (none in the main process).
    pids = [w.pid for w in getattr(getattr(loader, "_iterator", None), "_workers", [])]
    t0, main_cpu0, worker_cpu0 = time.perf_counter(), time.process_time(), sum(map(process_cpu_s, pids))
    n = 0
    for _ in range(batches):
        batch = next(stream)
        n += consume(batch)
        del batch  # free it before the next batch, as a training step does
    dt = time.perf_counter() - t0
    main_cpu, worker_cpu = time.process_time() - main_cpu0, sum(map(process_cpu_s, pids)) - worker_cpu0
    return {
        "workers": workers,
        "image_hw": list(hw),
        "batch_size": batch_size,
        "samples_per_s": round(n / dt, 1),
        "cpu_ms_per_batch": {
            "main": round(1e3 * main_cpu / batches, 2),
            "workers": round(1e3 * worker_cpu / batches, 2),
        },
        "batches": batches,
        "load_average_1min": round(os.getloadavg()[0], 2),
    }


def bench_readers(
    root: Path, cache_root: Path, workers: list[int], batches: int, repeats: int, **shape: object
) -> list:
    """``bench_reader`` for 0 workers and each of ``workers``, interleaved ``repeats`` times (so that a
    burst of load from other jobs hits every setting alike)."""
    return [
        bench_reader(root, cache_root, w, batches, **shape)
        for _ in range(repeats)
        for w in sorted({0, *workers})
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--length", type=int, default=80)
    parser.add_argument("--workers", type=int, nargs="+", default=[1])
    parser.add_argument("--batches", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=1, help="reader runs per worker count")
    parser.add_argument("--source", choices=("sim", "synthetic"), default="sim")
    parser.add_argument("--keep", type=Path, default=None, help="write the dataset here and keep it")
    parser.add_argument("--only", choices=("all", "reader"), default="all")
    parser.add_argument("--dataset", type=Path, default=None, help="existing dataset for --only reader")
    parser.add_argument("--reader-hw", type=int, nargs=2, default=[H, W], metavar=("H", "W"))
    parser.add_argument("--batch-size", type=int, default=32, help="reader batch size")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if (args.only == "reader") != (args.dataset is not None):
        parser.error("--only reader and --dataset PATH go together")
    if min(args.workers) < 0 or args.batches < 1 or args.repeats < 1 or args.batch_size < 1:
        parser.error("--workers must be >= 0, --batches, --repeats and --batch-size >= 1")
    shape = {"hw": tuple(args.reader_hw), "batch_size": args.batch_size}

    tmp = Path(tempfile.mkdtemp(prefix="bench_data_"))
    try:
        if args.only == "reader":
            readers = bench_readers(
                args.dataset, tmp / "cache", args.workers, args.batches, args.repeats, **shape
            )
            print(json.dumps({"reader": readers, "cpu_count": os.cpu_count()}, indent=2))
            return
        make = sim_episode if args.source == "sim" else synthetic_episode
        t0 = time.perf_counter()
        episodes = [make(s, args.length) for s in range(args.episodes)]
        t_make = time.perf_counter() - t0
        root = args.keep or tmp / "ds"
        t0 = time.perf_counter()
        with LeRobotWriter(root, push_features((H, W), (H, W))) as writer:
            for ep in episodes:
                writer.add_episode(ep)
        t_write = time.perf_counter() - t0
        frames = sum(ep.length for ep in episodes)
        disk = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())

        reader = LeRobotReader(root)
        t0 = time.perf_counter()
        FrameCache.build_or_load(reader, keys.IMAGE_TABLE, H, W, tmp / "cache-probe")
        t_cache = time.perf_counter() - t0

        result = {
            "source": args.source,
            "dataset": {"episodes": args.episodes, "frames": frames, "resolution": f"{W}x{H}"},
            "episode_generation_s": round(t_make, 2),
            "write": {
                "frames_per_s": round(frames / t_write, 1),
                "episodes_per_s": round(args.episodes / t_write, 2),
                "bytes_per_frame_on_disk": round(disk / frames),
                "codec": "libsvtav1",
            },
            "codec": bench_codecs(episodes[0].data[keys.IMAGE_TABLE], tmp),
            "cache": {"decode_frames_per_s_per_camera": round(frames / t_cache, 1)},
            "reader": bench_readers(root, tmp / "cache", args.workers, args.batches, args.repeats, **shape),
            "torch_threads": torch.get_num_threads(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": round(os.getloadavg()[0], 2),
        }
        print(json.dumps(result, indent=2))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
