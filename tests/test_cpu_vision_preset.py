"""``experiment=cpu_vision`` is camera-only at run time: the policy built from the real config reads
the two cameras, the EE state and the prompt, and nothing of the simulator's state."""

from __future__ import annotations

from pathlib import Path

import torch
from hydra.utils import instantiate
from torch.utils.data import default_collate

from tests.hydra_utils import compose_config
from upp import keys
from upp.data.synthetic import SyntheticPushDataset, dataset_stats
from upp.policy import Policy

CAMERA_ONLY = {keys.IMAGE_TABLE, keys.IMAGE_WRIST, keys.STATE, keys.GOAL}


def _policy_and_batch(tmp_path: Path) -> tuple[Policy, dict[str, torch.Tensor]]:
    cfg = compose_config("train", ["experiment=cpu_vision"], output_dir=tmp_path)
    # (.to() runs nn.Module._apply over every submodule: the crop must not shadow it)
    policy = instantiate(cfg.model).to("cpu", torch.float32)
    h, w = cfg.shape.image_height, cfg.shape.image_width
    ds = SyntheticPushDataset(4, cfg.shape.n_obs_steps, cfg.shape.horizon, h, w)
    policy.set_normalization(dataset_stats(ds))
    return policy, default_collate([ds[i] for i in range(2)])


def test_cpu_vision_reads_only_the_cameras_the_ee_state_and_the_prompt(tmp_path: Path):
    policy, batch = _policy_and_batch(tmp_path)
    assert set(policy.encoder.input_keys) == {keys.IMAGE_TABLE, keys.IMAGE_WRIST}
    assert policy.encoder.image_encoder is not None
    assert keys.ENV_STATE not in policy.normalized_keys()
    run_time = {k: v for k, v in batch.items() if k in CAMERA_ONLY}
    noise = torch.randn(2, policy.horizon, 7, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        chunk = policy.eval().predict_chunk(run_time, noise)
    assert chunk.shape == (2, policy.horizon, 7) and torch.isfinite(chunk).all()
    # The simulator's state, where a batch carries it, changes nothing.
    scrambled = {**run_time, keys.ENV_STATE: torch.randn_like(batch[keys.ENV_STATE]) * 10}
    with torch.no_grad():
        again = policy.predict_chunk(scrambled, noise)
    torch.testing.assert_close(again, chunk, rtol=0, atol=0)


def test_cpu_vision_trains_a_step_on_camera_only_batches(tmp_path: Path):
    policy, batch = _policy_and_batch(tmp_path)
    train_batch = {k: v for k, v in batch.items() if k in CAMERA_ONLY | {keys.ACTION, keys.ACTION_IS_PAD}}
    loss, _ = policy.train()(train_batch)
    loss.backward()
    assert torch.isfinite(loss)
    grads = [p.grad for p in policy.encoder.parameters() if p.requires_grad]
    assert grads and all(g is not None for g in grads), "the image encoder learns from the loss"
