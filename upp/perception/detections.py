"""The object poses a block detector sees in a dataset's table frames, as an ``ENV_STATE`` source
for training (``PushDataModule(env_state_source=...)``).

An object-pose policy trained on the simulator's true poses meets, camera-only, the detector's
poses: missed blocks, a few millimetres of error, slots in score order. Trained on these instead, it
learns from what it will read. The detections are computed once per dataset, detector and
resolution, over the same frame cache the policy trains from, and kept beside it (written
atomically, keyed by the detector file's sha256).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from upp import keys
from upp.data.cache import FrameCache
from upp.data.reader import LeRobotReader
from upp.fileio import atomic_path, atomic_write_text, file_sha256
from upp.models.detected_encoder import DetectedObjectEncoder
from upp.perception.training import load_detector

log = logging.getLogger(__name__)


class DetectedEnvState:
    """``(reader, table_frames, cache_dir) -> (N, MAX_OBJECTS * 4)``: the detector's poses per frame.

    Args:
        detector: the detector weights file (``scripts/train_detector.py``).
        camera: the table camera's calibration (the policy encoder's, ``${env.table_camera}``).
        point_height_m: the height detected centres are back-projected to (the encoder's).
        batch_size: frames per detector call.
    """

    def __init__(
        self,
        detector: str | Path,
        camera: Mapping[str, object] | object,
        point_height_m: float = 0.03,
        batch_size: int = 256,
    ) -> None:
        self.detector_path = Path(detector)
        if not self.detector_path.is_file():
            raise FileNotFoundError(f"detector weights {str(self.detector_path)!r} do not exist")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size!r}")
        detector_module, _ = load_detector(self.detector_path)
        self.encoder = DetectedObjectEncoder(
            detector=detector_module.config(), camera=camera, point_height_m=point_height_m
        )
        self.encoder.detector.load_state_dict(detector_module.state_dict())
        self.batch_size = int(batch_size)
        self.sha256 = file_sha256(self.detector_path)

    def __call__(self, reader: LeRobotReader, frames: FrameCache, cache_dir: Path) -> np.ndarray:
        h, w = frames.shape[-2:]
        stem = f"{keys.ENV_STATE}.detected_{self.sha256[:12]}_{h}x{w}"
        data_path, header_path = Path(cache_dir) / f"{stem}.npy", Path(cache_dir) / f"{stem}.json"
        header = {"detector_sha256": self.sha256, "dataset": reader.fingerprint(), "frames": len(frames)}
        if data_path.is_file() and header_path.is_file() and json.loads(header_path.read_text()) == header:
            return np.load(data_path)
        out = np.zeros((len(frames), keys.ENV_STATE_DIM), np.float32)
        t0 = time.monotonic()
        with torch.no_grad():
            for i in range(0, len(frames), self.batch_size):
                images = torch.from_numpy(
                    np.ascontiguousarray(frames[np.arange(i, min(i + self.batch_size, len(frames)))])
                )
                out[i : i + len(images)] = self.encoder.detect(images[:, None])[:, 0].numpy()
                if (i // self.batch_size) % 20 == 0:
                    log.info(
                        "detecting blocks in %s: %d/%d frames (%.0f s)",
                        reader.root,
                        i,
                        len(frames),
                        time.monotonic() - t0,
                    )
        with atomic_path(data_path) as tmp, open(tmp, "wb") as f:
            np.save(f, out)
        atomic_write_text(header_path, json.dumps(header))
        log.info(
            "detected blocks in %d frames of %s in %.0f s -> %s",
            len(frames),
            reader.root,
            time.monotonic() - t0,
            data_path,
        )
        return out
