"""Policy API: training step, guidance identities, null goal everywhere, action queue, param groups,
normalization in the checkpoint, input validation, and the real Hydra configs."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra.utils import instantiate

from tests.hydra_utils import compose_config
from tests.models.tiny import HEIGHT, WIDTH, single_thread, synthetic_batch, tiny_policy
from tests.numeric import REL_TOL, assert_close_f32, scale_of
from upp import keys
from upp.data.synthetic import SyntheticPushDataset, dataset_stats
from upp.policy import Policy
from upp.prompt import null_goal

pytestmark = pytest.mark.usefixtures("single_thread")
_ = single_thread  # the fixture is used through pytestmark


@pytest.mark.parametrize("objective", ["flow_matching", "diffusion"])
@pytest.mark.parametrize("conditioning", ["prompt", "goal_image", "none"])
def test_training_step_reaches_every_parameter(conditioning: str, objective: str):
    policy = tiny_policy(conditioning, objective).train()
    batch = synthetic_batch(4)
    loss, info = policy(batch)
    assert loss.shape == () and torch.isfinite(loss)
    assert all(v.shape == () and not v.requires_grad for v in info.values())
    loss.backward()
    no_grad = [n for n, p in policy.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not no_grad, f"parameters without gradient: {no_grad}"


def test_forward_leaves_the_batch_alone_and_masks_padding(monkeypatch: pytest.MonkeyPatch):
    policy = tiny_policy().train()
    batch = synthetic_batch(3)
    batch[keys.ACTION_IS_PAD][:, 10:] = True
    before = {k: v.clone() for k, v in batch.items()}
    seen = {}
    make_example = policy.objective.training_example
    monkeypatch.setattr(
        policy.objective, "training_example", lambda a: seen.setdefault("example", make_example(a))
    )
    policy.denoiser.register_forward_hook(lambda m, args, out: seen.setdefault("pred", out.detach()))
    loss, info = policy(batch)
    for k in before:
        assert torch.equal(batch[k], before[k]), f"forward modified {k}"
    err = (seen["pred"] - seen["example"].target).pow(2)  # (B, T_pred, 7)
    torch.testing.assert_close(loss.detach(), err[:, :10].mean())  # only the 10 real steps count
    assert not torch.allclose(loss.detach(), err.mean())
    assert float(info["action_pad_frac"]) == pytest.approx(6 / 16)


def _with_goal(batch: dict[str, torch.Tensor], goal: torch.Tensor) -> dict[str, torch.Tensor]:
    return {**batch, keys.GOAL: goal.expand_as(batch[keys.GOAL]).clone()}


def test_predict_chunk_shape_units_and_determinism():
    policy = tiny_policy().eval()
    batch = synthetic_batch(2)
    noise = torch.randn(2, 16, 7)
    a = policy.predict_chunk(batch, noise)
    assert a.shape == (2, 16, 7)
    torch.testing.assert_close(a, policy.predict_chunk(batch, noise))
    assert not torch.allclose(a, policy.predict_chunk(batch))  # fresh noise otherwise
    # Robot units: the untrained-but-random network's outputs land around the data's range, not [-1, 1].
    untrained = tiny_policy(randomize=False).eval()  # adaLN-Zero: v = 0, so A1 = A0 = 0 -> the range centre
    centre = untrained.normalizers["action"].center
    torch.testing.assert_close(untrained.predict_chunk(batch, torch.zeros(2, 16, 7)), centre.expand(2, 16, 7))
    with pytest.raises(ValueError, match="noise must have shape"):
        policy.predict_chunk(batch, torch.zeros(2, 16, 6))


@pytest.mark.parametrize(
    ("conditioning", "encoder"), [("prompt", "cnn"), ("goal_image", "cnn"), ("prompt", "objects_flat")]
)
def test_guidance_is_the_documented_combination_in_one_batched_pass(conditioning: str, encoder: str):
    """With K=1 the chunk is x0 + v(x0, 0), linear in v, so in robot units
    chunk(gamma) = gamma * chunk(g, no CFG) + (1 - gamma) * chunk(null, no CFG)."""
    batch = synthetic_batch(2)
    null_batch = dict(batch)
    if conditioning == "prompt":
        null_batch = _with_goal(batch, torch.from_numpy(null_goal()))
    else:
        null_batch[keys.GOAL_IMAGE] = torch.zeros_like(batch[keys.GOAL_IMAGE])
    noise = torch.randn(2, 16, 7)

    def chunk(b: dict[str, torch.Tensor], gamma: float) -> torch.Tensor:
        return (
            tiny_policy(conditioning, encoder=encoder, cfg_scale=gamma, num_inference_steps=1)
            .eval()
            .predict_chunk(b, noise)
        )

    cond, null = chunk(batch, 1.0), chunk(null_batch, 1.0)
    # The guided chunk comes from one 2B pass, the references from two B passes: other kernel
    # paths, so the comparison is relative to the magnitudes combined (tests/numeric.py).
    assert_close_f32(chunk(batch, 0.0), null)
    assert_close_f32(chunk(batch, 5.0), 5 * cond - 4 * null, 5 * cond, 4 * null)
    # The goal matters well beyond that tolerance, so the checks above can fail.
    assert float((cond - null).abs().max()) > 10 * REL_TOL * scale_of(5 * cond, 4 * null)


def test_denoiser_sees_2b_rows_once_per_step_and_the_encoder_once_per_chunk():
    policy = tiny_policy(cfg_scale=5.0).eval()
    calls = {"denoiser": [], "encoder": 0}
    policy.denoiser.register_forward_hook(lambda m, args, out: calls["denoiser"].append(args[0].shape[0]))
    policy.encoder.register_forward_hook(
        lambda m, args, out: calls.__setitem__("encoder", calls["encoder"] + 1)
    )
    policy.predict_chunk(synthetic_batch(3))
    assert calls["denoiser"] == [6] * policy.num_inference_steps and calls["encoder"] == 1


@pytest.mark.parametrize(
    ("conditioning", "encoder"), [("prompt", "cnn"), ("goal_image", "cnn"), ("prompt", "objects_flat")]
)
def test_null_goal_replaces_the_goal_everywhere(conditioning: str, encoder: str):
    """gamma = 0 uses only the null rows: then no change of the goal may reach the output
    (it would if g still entered the observation tokens, the AdaLN or, for the goal-relative
    object features, the encoder)."""
    policy = tiny_policy(conditioning, encoder=encoder, cfg_scale=0.0).eval()
    batch = synthetic_batch(2)
    other = synthetic_batch(2, seed=7)
    changed = {**batch, keys.GOAL: other[keys.GOAL], keys.GOAL_IMAGE: other[keys.GOAL_IMAGE]}
    noise = torch.randn(2, 16, 7)
    torch.testing.assert_close(policy.predict_chunk(batch, noise), policy.predict_chunk(changed, noise))
    policy.cfg_scale = 1.0  # positive control: conditioned, the goal does change the output
    assert not torch.allclose(policy.predict_chunk(batch, noise), policy.predict_chunk(changed, noise))


def test_forced_null_goal_in_training_ignores_the_goal(monkeypatch: pytest.MonkeyPatch):
    policy = tiny_policy().train()
    every_row = lambda b, device, force_drop=None: torch.ones(b, dtype=torch.bool, device=device)  # noqa: E731
    monkeypatch.setattr(policy.goal_encoder, "drop_mask", every_row)
    batch, other = synthetic_batch(2), synthetic_batch(2, seed=7)
    losses = []
    for goal in (batch[keys.GOAL], other[keys.GOAL]):
        torch.manual_seed(3)
        losses.append(policy({**batch, keys.GOAL: goal})[0])
    torch.testing.assert_close(losses[0], losses[1])


def test_select_action_replans_every_n_action_steps():
    policy = tiny_policy(n_action_steps=4).eval()
    batch = synthetic_batch(2)
    chunks: list[torch.Tensor] = []
    original = policy.predict_chunk

    def recording(b: dict[str, torch.Tensor], noise: torch.Tensor | None = None) -> torch.Tensor:
        assert b[keys.IMAGE_TABLE].shape == (2, 2, 3, HEIGHT, WIDTH)
        chunks.append(original(b, noise))
        return chunks[-1]

    policy.predict_chunk = recording  # type: ignore[method-assign]
    policy.reset()
    actions = []
    for t in range(9):
        obs = {k: batch[k][:, t % 2] for k in policy.observation_keys}
        actions.append(policy.select_action({**obs, keys.GOAL: batch[keys.GOAL]}))
    assert len(chunks) == 3 and all(a.shape == (2, 7) for a in actions)
    torch.testing.assert_close(torch.stack(actions[:4], 1), chunks[0][:, :4])
    torch.testing.assert_close(torch.stack(actions[4:8], 1), chunks[1][:, :4])
    policy.reset()
    policy.select_action(
        {**{k: batch[k][:, 0] for k in policy.observation_keys}, keys.GOAL: batch[keys.GOAL]}
    )
    assert len(chunks) == 4  # reset empties the queue
    with pytest.raises(KeyError, match="missing"):
        policy.select_action({keys.STATE: batch[keys.STATE][:, 0]})


def test_first_window_after_reset_repeats_the_first_observation():
    policy = tiny_policy().eval()
    batch = synthetic_batch(1)
    seen = []
    policy.predict_chunk = lambda b, noise=None: seen.append(b) or torch.zeros(1, 16, 7)  # type: ignore[method-assign]
    policy.reset()
    policy.select_action(
        {**{k: batch[k][:, 1] for k in policy.observation_keys}, keys.GOAL: batch[keys.GOAL]}
    )
    window = seen[0][keys.STATE]  # (1, T_obs, 7)
    torch.testing.assert_close(window[:, 0], window[:, 1])


def test_param_groups_partition_the_parameters():
    for encoder, has_backbone in (("cnn", True), ("lowdim", False)):
        policy = tiny_policy(encoder=encoder)
        groups = policy.param_groups()
        ids = [id(p) for g in groups.values() for p in g]
        assert sorted(ids) == sorted(id(p) for p in policy.parameters())
        assert len(set(ids)) == len(ids)
        assert bool(groups["backbone"]) == has_backbone
        if has_backbone:
            trunk = {id(p) for p in policy.encoder.image_encoder.trunk.parameters()}
            assert {id(p) for p in groups["backbone"]} == trunk


def test_normalization_travels_in_the_state_dict():
    policy = tiny_policy().eval()
    fresh = tiny_policy(randomize=False)
    fresh.normalizers["state"].is_set.fill_(False)
    fresh.normalizers["state"]._verified = False
    fresh.load_state_dict(policy.state_dict())
    batch, noise = synthetic_batch(2), torch.randn(2, 16, 7)
    torch.testing.assert_close(fresh.eval().predict_chunk(batch, noise), policy.predict_chunk(batch, noise))
    assert any(k.startswith("normalizers.action.") for k in policy.state_dict())


def test_missing_normalization_and_bad_inputs_are_clear_errors():
    policy = tiny_policy()
    with pytest.raises(KeyError, match="missing keys"):
        policy.set_normalization({keys.STATE: {"min": torch.zeros(7), "max": torch.ones(7)}})
    batch = synthetic_batch(2)
    with pytest.raises(KeyError, match=keys.GOAL):
        policy({k: v for k, v in batch.items() if k != keys.GOAL})
    with pytest.raises(ValueError, match="must be uint8"):
        policy({**batch, keys.IMAGE_TABLE: batch[keys.IMAGE_TABLE].float()})
    with pytest.raises(ValueError, match="must have shape"):
        policy({**batch, keys.STATE: batch[keys.STATE][:, :1]})
    sized = tiny_policy(image_shape=(240, 320))
    with pytest.raises(ValueError, match="\\(240, 320\\)"):
        sized.predict_chunk(batch)
    with pytest.raises(ValueError, match="n_action_steps"):
        tiny_policy(n_action_steps=17)
    with pytest.raises(ValueError, match="needs an image encoder"):
        tiny_policy(encoder="lowdim", crop_ratio=0.9)
    with pytest.raises(ValueError, match="encodes the goal"):
        tiny_policy("goal_image", encoder="lowdim")


def test_required_keys_follow_the_components():
    assert set(tiny_policy("prompt").required_keys) == {
        keys.IMAGE_TABLE,
        keys.IMAGE_WRIST,
        keys.STATE,
        keys.GOAL,
        keys.ACTION,
    }
    assert keys.GOAL_IMAGE in tiny_policy("goal_image").required_keys
    low = tiny_policy("none", encoder="lowdim")
    assert set(low.required_keys) == {keys.ENV_STATE, keys.STATE, keys.ACTION}
    assert low.conditioning == "none" and not low.uses_guidance
    loss, _ = low.train()(synthetic_batch(2))
    assert torch.isfinite(loss)


def test_crop_policy_trains_and_samples():
    policy = tiny_policy(crop_ratio=0.9)
    loss, _ = policy.train()(synthetic_batch(2))
    assert torch.isfinite(loss)
    assert policy.eval().predict_chunk(synthetic_batch(2)).shape == (2, 16, 7)


@pytest.mark.parametrize(
    "overrides",
    [
        ["model/objective=flow_matching", "model/conditioning=prompt"],
        ["model/objective=flow_matching", "model/conditioning=goal_image"],
        ["model/objective=diffusion", "model/conditioning=prompt"],
        ["model/objective=diffusion", "model/conditioning=goal_image"],
        ["model/encoder=lowdim", "model/conditioning=none"],
        ["model/encoder=objects", "model/conditioning=prompt", "model.action_frame=relative"],
    ],
    ids=lambda o: ",".join(s.split("=")[1] for s in o),
)
def test_the_ablation_grid_builds_from_the_real_configs(overrides: list[str], tmp_path: Path):
    shrink = [
        "model/encoder=small_cnn",
        "model/denoiser=dit_tiny",
        "model.encoder.backbone.channels=[8,16]",
        "model.crop_ratio=0.9",
        f"shape.image_height={HEIGHT}",
        f"shape.image_width={WIDTH}",
    ]
    if "model/encoder=lowdim" in overrides or "model/encoder=objects" in overrides:
        shrink = [s for s in shrink if "encoder" not in s and "crop" not in s]
    cfg = compose_config("train", [*shrink, *overrides], output_dir=tmp_path)
    policy = instantiate(cfg.model)
    assert isinstance(policy, Policy)
    assert policy.image_shape == (HEIGHT, WIDTH) and policy.horizon == cfg.shape.horizon
    policy.set_normalization(dataset_stats(SyntheticPushDataset(8, 2, 16, HEIGHT, WIDTH)))
    loss, _ = policy.train()(synthetic_batch(2))
    loss.backward()
    assert policy.eval().predict_chunk(synthetic_batch(2)).shape == (2, 16, 7)
    assert policy.conditioning == next(o.split("=")[1] for o in overrides if "conditioning" in o)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_chunk_sampling_has_no_host_synchronisation_on_cuda():
    policy = tiny_policy(cfg_scale=5.0).eval().cuda()
    batch = {k: v.cuda() for k, v in synthetic_batch(2).items()}
    noise = torch.randn(2, 16, 7, device="cuda")
    policy.predict_chunk(batch, noise)  # first call checks the normalization stats once (one sync)
    torch.cuda.set_sync_debug_mode("error")
    try:
        out = policy.predict_chunk(batch, noise)
    finally:
        torch.cuda.set_sync_debug_mode("default")
    assert out.shape == (2, 16, 7)


def test_an_episode_ordered_policy_needs_the_start_poses_and_select_action_keeps_them():
    policy = tiny_policy(encoder="objects_episode").eval()
    batch = synthetic_batch(2)
    with pytest.raises(KeyError, match=r"batch is missing \['observation.environment_state.start'\]"):
        policy.predict_chunk(batch)
    batch[keys.ENV_STATE_START] = batch[keys.ENV_STATE][:, 0]
    assert policy.predict_chunk(batch).shape == (2, policy.horizon, 7)
    loss, _ = policy.train()(batch)
    assert torch.isfinite(loss)
    policy.eval().reset()
    obs = {k: batch[k][:, -1] for k in policy.observation_keys} | {keys.GOAL: batch[keys.GOAL]}
    assert policy.select_action(obs).shape == (2, 7)  # the controller took the start from obs
