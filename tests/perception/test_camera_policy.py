"""A camera-only policy composed from the shipped object-pose policy and a block detector: it reads
only the images, the EE pose and the prompt; it loads through the runtime and exports."""

from __future__ import annotations

import pytest
import torch

from tests.numeric import assert_close_f32
from upp import keys
from upp.checkpoint import load_policy
from upp.export import check_parity, example_batch, export_policy
from upp.models.detector import BlockDetector
from upp.perception.compose import compose_camera_policy
from upp.perception.training import save_detector
from upp.runtime.loading import load_policy_file


@pytest.fixture(scope="module")
def camera_ckpt(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("camera")
    torch.manual_seed(0)
    save_detector(tmp / "det.pt", BlockDetector(), {"val": {"note": "untrained"}})
    compose_camera_policy("cpu_x3", tmp / "det.pt", tmp / "cam.ckpt")
    return tmp / "cam.ckpt"


def test_the_composed_policy_reads_images_ee_and_prompt_only(camera_ckpt):
    loaded = load_policy_file(camera_ckpt)
    assert keys.ENV_STATE not in loaded.observation_keys
    assert set(loaded.observation_keys) == {keys.IMAGE_TABLE, keys.STATE}
    assert loaded.goal_keys == (keys.GOAL,)


def test_the_composed_policy_acts_as_the_object_policy_on_what_the_detector_sees(camera_ckpt):
    camera, _ = load_policy(camera_ckpt)
    plain, _ = load_policy("cpu_x3")
    batch = example_batch(camera, batch_size=2, seed=3)
    noise = torch.randn(2, camera.horizon, keys.ACTION_DIM, generator=torch.Generator().manual_seed(0))
    seen = camera.encoder.detect(batch[keys.IMAGE_TABLE])
    plain_batch = {k: v for k, v in batch.items() if k != keys.IMAGE_TABLE} | {keys.ENV_STATE: seen}
    with torch.no_grad():
        got = camera.predict_chunk(batch, noise)
        want = plain.predict_chunk(plain_batch, noise)
    assert_close_f32(got, want)


def test_the_composed_policy_exports_with_parity(camera_ckpt, tmp_path):
    policy, _ = load_policy(camera_ckpt)
    batch = example_batch(policy, batch_size=1, seed=1)
    noise = torch.randn(1, policy.horizon, keys.ACTION_DIM, generator=torch.Generator().manual_seed(1))
    traced = export_policy(policy, batch, noise, tmp_path / "cam.pt")
    assert check_parity(policy, traced, batch, noise, rtol=1e-4) >= 0.0


def test_a_missing_policy_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        compose_camera_policy(tmp_path / "none.ckpt", tmp_path / "det.pt", tmp_path / "out.ckpt")


def test_the_detector_of_a_camera_policy_goes_behind_another_policy(tmp_path):
    """--detector cpu_x3_36k_cam: the shipped camera-only policy's detector, bit for bit, in front
    of another object-pose policy; a checkpoint without a detector is refused by name."""
    from upp.perception.compose import detector_of_camera_policy

    compose_camera_policy("cpu_x3", "cpu_x3_36k_cam", tmp_path / "cam.ckpt")
    shipped, _ = load_policy("cpu_x3_36k_cam")
    composed, _ = load_policy(tmp_path / "cam.ckpt")
    want = shipped.encoder.detector.state_dict()
    for k, v in composed.encoder.detector.state_dict().items():
        assert torch.equal(v, want[k]), k
    plain, _ = load_policy("cpu_x3")
    for k, v in plain.denoiser.state_dict().items():
        assert torch.equal(composed.denoiser.state_dict()[k], v), k
    detector, meta = detector_of_camera_policy("cpu_x3_36k_cam")
    assert isinstance(detector, BlockDetector) and meta["from_camera_policy"] == "cpu_x3_36k_cam"
    with pytest.raises(ValueError, match="is not a camera-only policy"):
        detector_of_camera_policy("cpu_x3")
