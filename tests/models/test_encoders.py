"""Image trunks (weights only from local files), spatial softmax, camera / low-dim / observation encoders."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
import torch
import torchvision
from torch import nn

from upp import keys
from upp.models.backbones import ResNetTrunk, SmallCNN, resolve_weights_file
from upp.models.image_encoder import CameraEncoder, ImageEncoder, SpatialSoftmax
from upp.models.lowdim_encoder import LowDimEncoder
from upp.models.obs_encoder import ObservationEncoder


def _has(module: nn.Module, kind: type) -> bool:
    return any(isinstance(m, kind) for m in module.modules())


def test_spatial_softmax_finds_a_peak():
    pool = SpatialSoftmax(in_channels=1, num_keypoints=1)
    with torch.no_grad():
        pool.heatmap.weight.fill_(1.0)
        pool.heatmap.bias.zero_()
    fmap = torch.zeros(1, 1, 5, 9)
    fmap[0, 0, 1, 6] = 50.0  # row 1 of 5, column 6 of 9
    kp = pool(fmap)
    torch.testing.assert_close(kp, torch.tensor([[6 / 8 * 2 - 1, 1 / 4 * 2 - 1]]), atol=1e-4, rtol=0)


def test_untrained_resnet_uses_groupnorm_and_drops_the_head():
    trunk = ResNetTrunk("resnet18", weights=None)
    assert trunk.weights_source == "none" and not trunk.pretrained
    assert not _has(trunk, nn.BatchNorm2d) and _has(trunk, nn.GroupNorm)
    assert trunk(torch.zeros(1, 3, 64, 96)).shape == (1, 512, 2, 3)


def test_imagenet_weights_load_from_a_local_file_only(tmp_path: Path):
    reference = torchvision.models.resnet18(weights=None)
    path = tmp_path / "r18.pth"
    torch.save(reference.state_dict(), path)
    trunk = ResNetTrunk("resnet18", weights="imagenet", weights_path=str(path))
    assert trunk.weights_source == f"file:{path}" and trunk.pretrained
    assert _has(trunk, nn.BatchNorm2d)  # pretrained: the BatchNorm statistics are part of the weights
    torch.testing.assert_close(trunk.body[0].weight, reference.conv1.weight)
    enc = ImageEncoder(trunk)
    torch.testing.assert_close(enc.mean.flatten(), torch.tensor([0.485, 0.456, 0.406]))


def test_imagenet_weights_from_the_hub_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path))
    cached = resolve_weights_file("resnet18", None)
    assert cached.parent == tmp_path / "checkpoints" and cached.name.startswith("resnet18-")
    cached.parent.mkdir(parents=True)
    torch.save(torchvision.models.resnet18(weights=None).state_dict(), cached)
    assert ResNetTrunk("resnet18", weights="imagenet").weights_source == f"hub_cache:{cached}"


def test_missing_weights_fall_back_loudly_or_fail(tmp_path: Path, caplog: pytest.LogCaptureFixture):
    missing = str(tmp_path / "nope.pth")
    with caplog.at_level(logging.WARNING):
        trunk = ResNetTrunk("resnet18", weights="imagenet", weights_path=missing)
    assert trunk.weights_source == "none" and "not found" in caplog.text
    assert not _has(trunk, nn.BatchNorm2d)
    with pytest.raises(FileNotFoundError, match="nothing is downloaded"):
        ResNetTrunk("resnet18", weights="imagenet", weights_path=missing, weights_required=True)
    with pytest.raises(ValueError, match="arch must be one of"):
        ResNetTrunk("resnet50")
    with pytest.raises(ValueError, match="weights must be one of"):
        ResNetTrunk("resnet18", weights="imagenet21k")


def test_camera_encoder_shares_one_backbone_across_cameras():
    enc = CameraEncoder(SmallCNN((8, 16), groups=4), num_keypoints=4)
    assert sum(isinstance(m, SmallCNN) for m in enc.modules()) == 1
    img = torch.randint(0, 255, (2, 2, 3, 32, 48), dtype=torch.uint8)
    feats = enc({keys.IMAGE_TABLE: img, keys.IMAGE_WRIST: img})
    assert feats.shape == (2, 2, 2 * 8) and enc.out_dim == 16
    torch.testing.assert_close(feats[..., :8], feats[..., 8:])  # same image, same weights -> same features
    with pytest.raises(ValueError, match="must be uint8"):
        enc.image_encoder(img.float())
    with pytest.raises(ValueError, match="share one shape"):
        enc({keys.IMAGE_TABLE: img, keys.IMAGE_WRIST: img[..., :40]})


def test_lowdim_and_observation_encoders():
    low = LowDimEncoder(hidden_dim=32, out_dim=16)
    feats = low({keys.ENV_STATE: torch.randn(3, 2, keys.ENV_STATE_DIM)})
    assert feats.shape == (3, 2, 16) and low.image_encoder is None
    obs = ObservationEncoder(feature_dim=16, state_dim=7, goal_dim=8, n_obs_steps=2, dim=32, num_heads=4)
    tokens = obs(feats, torch.randn(3, 2, 7), torch.randn(3, 8))
    assert tokens.shape == (3, 2, 32)
    with pytest.raises(ValueError, match="expected 2 observation steps"):
        obs(feats[:, :1], torch.randn(3, 1, 7), torch.randn(3, 8))


def test_rebuilding_with_the_wrong_norm_is_a_clear_error(tmp_path: Path):
    path = tmp_path / "r18.pth"
    torch.save(torchvision.models.resnet18(weights=None).state_dict(), path)
    trained = ResNetTrunk("resnet18", weights="imagenet", weights_path=str(path))  # BatchNorm
    elsewhere = ResNetTrunk("resnet18", weights="imagenet", weights_path=str(tmp_path / "missing.pth"))
    assert (trained.norm, elsewhere.norm) == ("batch", "group")
    with pytest.raises(RuntimeError, match="rebuild it with norm='batch'"):
        elsewhere.load_state_dict(trained.state_dict())
    rebuilt = ResNetTrunk("resnet18", weights=None, norm="batch")
    rebuilt.load_state_dict(trained.state_dict())
    torch.testing.assert_close(rebuilt.body[1].running_var, trained.body[1].running_var)
