"""Block detector: targets and decoding invert each other, the loss, learning on synthetic blocks,
and the detected-object encoder reading only the table image."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from tests.numeric import assert_close_f32
from upp import keys
from upp.camera import CameraConfig
from upp.models.detected_encoder import DetectedObjectEncoder
from upp.models.detector import BlockDetector, detector_loss, detector_targets
from upp.models.object_encoder import ObjectTokenEncoder
from upp.models.table_projection import TableProjection

GRID = (12, 16)


def _maps_from_targets(t: dict[str, torch.Tensor], grid: tuple[int, int]) -> torch.Tensor:
    """Head maps whose heat is the target heatmap and whose offsets / angles are the targets'."""
    b, n = t["cell"].shape
    heat = t["heat"].clamp(1e-4, 1 - 1e-4)
    maps = torch.zeros(b, 5, grid[0] * grid[1])
    maps[:, 0] = torch.log(heat / (1 - heat)).flatten(1)
    for i in range(b):
        for j in range(n):
            if t["mask"][i, j]:
                maps[i, 1:3, t["cell"][i, j]] = t["offset"][i, j]
                maps[i, 3:5, t["cell"][i, j]] = t["angle"][i, j]
    return maps.reshape(b, 5, *grid)


def test_decoding_the_targets_gives_back_the_centres_and_angles():
    uv = torch.tensor([[[0.20, 0.30], [0.71, 0.52], [0.45, 0.83], [0.0, 0.0]]])
    theta = torch.tensor([[0.3, -1.2, 1.5, 0.0]])
    present = torch.tensor([[1.0, 1.0, 1.0, 0.0]])
    t = detector_targets(uv, theta, present, GRID)
    assert t["heat"].shape == (1, *GRID) and float(t["heat"].max()) == pytest.approx(1.0)
    assert int((t["heat"] >= 1 - 1e-6).sum()) == 3  # one peak cell per present object
    det = BlockDetector(max_objects=4)
    got_uv, got_theta, score = det.decode(_maps_from_targets(t, GRID))
    assert (score[0, :3] > 0.99).all() and score[0, 3] < det.score_threshold
    order = [int(torch.argmin((got_uv[0, :3] - uv[0, j]).norm(dim=-1))) for j in range(3)]
    assert sorted(order) == [0, 1, 2]
    assert_close_f32(got_uv[0, order], uv[0, :3])
    diff = (got_theta[0, order] - theta[0, :3]) % math.pi
    assert torch.minimum(diff, math.pi - diff).max() < 1e-5  # modulo pi: a cuboid's symmetry


def test_loss_vanishes_for_offsets_and_angles_at_their_targets():
    uv = torch.tensor([[[0.3, 0.4], [0.6, 0.6]]])
    t = detector_targets(uv, torch.tensor([[0.5, -0.5]]), torch.ones(1, 2), GRID)
    losses = detector_loss(_maps_from_targets(t, GRID), t)
    assert float(losses["offset"]) < 1e-6 and float(losses["angle"]) < 1e-6
    assert 0 < float(losses["heat"]) < 0.1  # the clamped logits are near, not at, the target
    wrong = detector_loss(torch.zeros(1, 5, *GRID), t)
    assert all(torch.isfinite(v) for v in wrong.values()) and float(wrong["heat"]) > 1.0


def test_objects_outside_the_image_and_empty_slots_give_no_target():
    t = detector_targets(
        torch.tensor([[[1.3, 0.5], [0.5, 0.5]]]), torch.zeros(1, 2), torch.tensor([[1.0, 0.0]]), GRID
    )
    assert not t["mask"].any() and float(t["heat"].max()) == 0.0


def test_table_projection_inverts_itself_and_matches_the_object_encoder():
    cam = CameraConfig()
    proj, enc = TableProjection(cam, 0.03), ObjectTokenEncoder(cam, point_height_m=0.03)
    xy = torch.tensor([[0.2, -0.2], [0.4, 0.25], [0.3, 0.0]])
    assert_close_f32(proj.project(xy), enc.project(xy))
    assert_close_f32(proj.back_project(proj.project(xy)), xy)


def _encoders() -> tuple[DetectedObjectEncoder, ObjectTokenEncoder]:
    kwargs = dict(
        camera=CameraConfig(), ee_relative_scale_m=0.1, layout="flat", goal_relative=True, hidden_dim=32
    )
    torch.manual_seed(0)
    detected = DetectedObjectEncoder(**kwargs)
    plain = ObjectTokenEncoder(**kwargs)
    plain.load_state_dict({k: v for k, v in detected.state_dict().items() if not k.startswith("detector.")})
    return detected, plain


def test_the_detected_encoder_reads_only_the_table_image_and_feeds_the_object_tokens():
    detected, plain = _encoders()
    assert detected.input_keys == (keys.IMAGE_TABLE,)
    g = torch.Generator().manual_seed(1)
    images = torch.randint(0, 256, (2, 2, 3, 48, 64), dtype=torch.uint8, generator=g)
    ee = torch.rand(2, 2, keys.STATE_DIM, generator=g)
    goal = torch.zeros(2, 8)
    goal[:, 1], goal[:, 4:] = 1.0, 0.5
    poses = detected.detect(images)
    assert poses.shape == (2, 2, keys.ENV_STATE_DIM) and torch.isfinite(poses).all()
    slots = poses.reshape(2, 2, keys.MAX_OBJECTS, 4)
    assert ((slots[..., 3] == 0) <= (slots.abs().sum(-1) == 0)).all()  # absent slots are all zero
    batch = {keys.IMAGE_TABLE: images, keys.STATE_RAW: ee}
    want = plain({keys.ENV_STATE: poses, keys.STATE_RAW: ee}, goal)
    assert_close_f32(detected(batch, goal), want)
    assert not any(p.requires_grad for p in detected.detector.parameters())  # frozen
    detected.train()
    assert not detected.detector.training


def test_bad_detector_inputs_are_clear_errors(tmp_path):
    det = BlockDetector()
    with pytest.raises(ValueError, match="divisible by 8"):
        det(torch.zeros(1, 3, 50, 64, dtype=torch.uint8))
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        det(torch.zeros(3, 48, 64))
    with pytest.raises(ValueError, match="score_threshold"):
        BlockDetector(score_threshold=1.5)
    with pytest.raises(FileNotFoundError, match=r"nope\.pt"):
        DetectedObjectEncoder(camera=CameraConfig(), detector_weights=str(tmp_path / "nope.pt"))


def _synthetic_blocks(n: int, rng: np.random.Generator) -> tuple[torch.Tensor, ...]:
    """Beige 32 x 48 images with 1-3 red rotated bars; their centres (normalized) and angles."""
    images = np.zeros((n, 32, 48, 3), np.uint8)
    uv = np.zeros((n, 3, 2), np.float32)
    theta = np.zeros((n, 3), np.float32)
    present = np.zeros((n, 3), np.float32)
    for i in range(n):
        images[i] = (170, 160, 140)
        for j in range(int(rng.integers(1, 4))):
            for _ in range(20):  # keep bars apart
                c = rng.uniform([6, 6], [42, 26])
                if all(np.linalg.norm(c - uv[i, k] * [48, 32]) > 10 for k in range(j)):
                    break
            a = rng.uniform(-math.pi / 2, math.pi / 2)
            box = cv2.boxPoints(((float(c[0]), float(c[1])), (11.0, 3.5), math.degrees(a)))
            cv2.fillConvexPoly(images[i], np.round(box * 16).astype(np.int32), (200, 20, 20), cv2.LINE_AA, 4)
            uv[i, j], theta[i, j], present[i, j] = c / [48, 32], a, 1.0
    tensors = (torch.from_numpy(a) for a in (uv, theta, present))
    return (torch.from_numpy(images).permute(0, 3, 1, 2).contiguous(), *tensors)  # type: ignore[return-value]


def test_the_detector_learns_to_find_synthetic_blocks():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    images, uv, theta, present = _synthetic_blocks(256, rng)
    det = BlockDetector(channels=(16, 32, 32), decoder_channels=32, max_objects=3)
    opt = torch.optim.AdamW(det.parameters(), lr=3e-3)
    grid = (32 // det.stride, 48 // det.stride)
    for _ in range(150):
        idx = torch.from_numpy(rng.choice(256, 24, replace=False))
        loss = detector_loss(det(images[idx]), detector_targets(uv[idx], theta[idx], present[idx], grid))[
            "total"
        ]
        opt.zero_grad()
        loss.backward()
        opt.step()
    test_images, test_uv, _, test_present = _synthetic_blocks(64, np.random.default_rng(1))
    with torch.no_grad():
        got, _, score = det.decode(det(test_images))
    errors, found = [], 0
    for i in range(64):
        for j in np.flatnonzero(test_present[i].numpy()):
            d = ((got[i] - test_uv[i, j]) * torch.tensor([48.0, 32.0])).norm(dim=-1)
            d[score[i] < det.score_threshold] = float("inf")
            if float(d.min()) < 2.0:  # pixels
                found += 1
                errors.append(float(d.min()))
    n = int(test_present.sum())
    assert found / n > 0.9, f"found {found} of {n} blocks"
    assert np.median(errors) < 1.0, f"median centre error {np.median(errors):.2f} px"
