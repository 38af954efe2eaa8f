"""Training an object-pose policy on what a block detector sees: the data module's ENV_STATE comes
from the detector over the training frames, computed once and reused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.data.conftest import default_episodes, write_dataset
from upp import keys
from upp.camera import CameraConfig
from upp.data.datamodule import PushDataModule
from upp.models.detector import BlockDetector
from upp.perception.detections import DetectedEnvState
from upp.perception.training import save_detector


def _module(root, tmp_path, source):
    dm = PushDataModule(
        root,
        batch_size=4,
        num_workers=0,
        image_height=48,
        image_width=64,
        cache_root=tmp_path / "cache",
        val_fraction=0.2,
        env_state_source=source,
    )
    dm.setup("fit")
    return dm


def test_env_state_comes_from_the_detector_over_the_training_frames(tmp_path):
    root = write_dataset(tmp_path / "ds", default_episodes())
    torch.manual_seed(0)
    save_detector(tmp_path / "det.pt", BlockDetector(score_threshold=0.05), {})
    source = DetectedEnvState(tmp_path / "det.pt", CameraConfig())
    dm = _module(root, tmp_path, source)
    batch = next(iter(dm.train_dataloader()))
    images = batch[keys.IMAGE_TABLE]  # (B, T_obs, 3, H, W): the frames the detector saw
    with torch.no_grad():
        want = source.encoder.detect(images)
    torch.testing.assert_close(batch[keys.ENV_STATE], want, atol=1e-5, rtol=1e-5)
    assert (batch[keys.ENV_STATE].reshape(*want.shape[:2], keys.MAX_OBJECTS, 4)[..., 3] > 0).any()
    cached = sorted((tmp_path / "cache").rglob("*.detected_*.npy"))
    assert len(cached) == 1
    stamp = cached[0].stat().st_mtime_ns
    _module(root, tmp_path, source)  # a second run reads the cache
    assert cached[0].stat().st_mtime_ns == stamp
    plain = _module(root, tmp_path, None)
    assert not np.allclose(
        next(iter(plain.train_dataloader()))[keys.ENV_STATE].numpy(), batch[keys.ENV_STATE].numpy()
    )


def test_a_bad_env_state_source_is_a_clear_error(tmp_path):
    root = write_dataset(tmp_path / "ds", default_episodes())
    with pytest.raises(FileNotFoundError, match="do not exist"):
        DetectedEnvState(tmp_path / "missing.pt", CameraConfig())
    with pytest.raises(ValueError, match="expected"):
        _module(root, tmp_path, lambda reader, frames, cache_dir: np.zeros((3, 24), np.float32))
    with pytest.raises(TypeError, match="callable"):
        PushDataModule(root, env_state_source="not callable")
