"""Object tokens: projection into the prompt's image frame, symmetry, empty slots, set structure."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from upp import keys
from upp.camera import CameraConfig, world_camera
from upp.models.object_encoder import OBJECT_TOKEN_FEATURES, ObjectTokenEncoder
from upp.models.obs_encoder import ObservationEncoder


def env_state(poses: list[tuple[float, float, float]], batch: int = 1, steps: int = 2) -> torch.Tensor:
    """(batch, steps, MAX_OBJECTS * 4) with ``poses`` in the first slots, the rest empty."""
    out = torch.zeros(keys.MAX_OBJECTS, keys.OBJECT_FEATURES)
    for i, (x, y, th) in enumerate(poses):
        out[i] = torch.tensor([x, y, th, 1.0])
    return out.reshape(1, 1, -1).expand(batch, steps, -1).clone()


def test_projection_matches_the_simulator_camera_at_any_resolution():
    cam_cfg = CameraConfig()
    enc = ObjectTokenEncoder(cam_cfg, point_height_m=0.03)
    rng = np.random.default_rng(0)
    xy = np.c_[rng.uniform(0.15, 0.45, 50), rng.uniform(-0.3, 0.3, 50)]
    for w, h in ((320, 240), (128, 96)):
        ref = world_camera(cam_cfg, w, h).project(np.c_[xy, np.full(50, 0.03)]) / [w, h]
        got = enc.project(torch.tensor(xy, dtype=torch.float32)).numpy()
        np.testing.assert_allclose(got, ref, atol=1e-5)


def test_features_are_symmetric_mod_pi_and_empty_slots_are_zero():
    enc = ObjectTokenEncoder(CameraConfig())
    a = enc.object_features(env_state([(0.3, 0.1, 0.4), (0.2, -0.1, -1.2)]))
    b = enc.object_features(env_state([(0.3, 0.1, 0.4 + math.pi), (0.2, -0.1, -1.2 - math.pi)]))
    assert a.shape == (1, 2, keys.MAX_OBJECTS, OBJECT_TOKEN_FEATURES)
    torch.testing.assert_close(a, b, atol=1e-5, rtol=0)
    assert torch.all(a[..., 2:, :] == 0) and torch.all(a[..., :2, 0] == 1)
    # x, y scale the workspace to [-1, 1]: its corner (0.45, 0.30) maps to (1, 1).
    c = enc.object_features(env_state([(0.45, 0.30, 0.0)]))
    torch.testing.assert_close(c[0, 0, 0, 1:3], torch.ones(2))


def test_object_tokens_are_a_set_for_the_observation_encoder():
    torch.manual_seed(0)
    enc = ObjectTokenEncoder(CameraConfig(), hidden_dim=16, out_dim=8)
    obs = ObservationEncoder(feature_dim=8, state_dim=7, goal_dim=8, n_obs_steps=2, dim=16, num_heads=2)
    poses = [(0.3, 0.1, 0.4), (0.2, -0.1, -1.2), (0.4, 0.2, 0.0)]
    state, goal = torch.randn(1, 2, 7), torch.randn(1, 8)
    feats = enc({keys.ENV_STATE: env_state(poses)})
    assert feats.shape == (1, 2, keys.MAX_OBJECTS, 8)
    tokens = obs(feats, state, goal)  # (B, T * N, D)
    assert tokens.shape == (1, 2 * keys.MAX_OBJECTS, 16)
    # Reordering the object slots reorders the tokens and nothing else (no slot order to learn).
    perm = [2, 0, 1]
    swapped = obs(enc({keys.ENV_STATE: env_state([poses[i] for i in perm])}), state, goal)
    t = tokens.reshape(1, 2, keys.MAX_OBJECTS, 16)
    s = swapped.reshape(1, 2, keys.MAX_OBJECTS, 16)
    torch.testing.assert_close(s[:, :, :3], t[:, :, perm], atol=1e-5, rtol=1e-5)


def test_bad_calibration_and_inputs_are_clear_errors():
    with pytest.raises(KeyError, match="missing"):
        ObjectTokenEncoder({"pos_m": [0.5, 0.3, 0.4]})
    with pytest.raises(ValueError, match="workspace bounds"):
        ObjectTokenEncoder(CameraConfig(), workspace_x_m=(0.4, 0.1))
    with pytest.raises(ValueError, match="features"):
        ObjectTokenEncoder(CameraConfig()).object_features(torch.zeros(1, 2, 20))


def test_ee_relative_offsets_follow_the_raw_ee_and_nothing_else_does():
    enc = ObjectTokenEncoder(CameraConfig(), ee_relative_scale_m=0.1)
    assert enc.reads_raw_state and enc.num_features == OBJECT_TOKEN_FEATURES + 2
    poses = env_state([(0.3, 0.1, 0.4), (0.2, -0.1, -1.2)])
    ee = torch.zeros(1, 2, keys.STATE_DIM)
    ee[:, 0, :2] = torch.tensor([0.25, 0.0])
    ee[:, 1, :2] = torch.tensor([0.28, 0.05])
    f = enc.object_features(poses, ee)
    # Offsets are (object - EE at the same step) / 0.1 m; empty slots stay all-zero.
    torch.testing.assert_close(f[0, 0, 0, -2:], torch.tensor([0.5, 1.0]), atol=1e-5, rtol=0)
    torch.testing.assert_close(f[0, 1, 1, -2:], torch.tensor([-0.8, -1.5]), atol=1e-5, rtol=0)
    assert torch.all(f[..., 2:, :] == 0)
    # Moving the EE changes the offsets only; the other features are the plain encoder's.
    plain = ObjectTokenEncoder(CameraConfig()).object_features(poses)
    torch.testing.assert_close(f[..., :OBJECT_TOKEN_FEATURES], plain)
    with pytest.raises(ValueError, match="raw EE state"):
        enc.object_features(poses)
    with pytest.raises(ValueError, match="ee_relative_scale_m"):
        ObjectTokenEncoder(CameraConfig(), ee_relative_scale_m=0.0)


def test_the_policy_hands_the_raw_ee_state_to_the_object_encoder():
    from tests.models.tiny import tiny_policy

    policy = tiny_policy(encoder="objects")
    assert policy.encoder.reads_raw_state
    batch = {
        keys.STATE: torch.tensor([[[0.25, 0.0, 0.008, 1, 0, 0, 0], [0.28, 0.05, 0.008, 1, 0, 0, 0]]]),
        keys.ENV_STATE: env_state([(0.3, 0.1, 0.4)]),
        keys.GOAL: torch.zeros(1, 8),
    }
    data = policy._prepare(batch)
    torch.testing.assert_close(data[keys.STATE_RAW], batch[keys.STATE])
    assert not torch.equal(data[keys.STATE], batch[keys.STATE])  # the policy's q is normalized


def test_flat_layout_gives_one_token_per_step_from_every_slot():
    torch.manual_seed(0)
    enc = ObjectTokenEncoder(CameraConfig(), hidden_dim=16, out_dim=8, ee_relative_scale_m=0.1, layout="flat")
    assert enc.tokens_per_step == 1
    poses = [(0.3, 0.1, 0.4), (0.2, -0.1, -1.2)]
    ee = torch.zeros(1, 2, keys.STATE_DIM)
    batch = {keys.ENV_STATE: env_state(poses), keys.STATE_RAW: ee}
    out = enc(batch)
    assert out.shape == (1, 2, 8)
    # Every slot reaches the token: moving the second object changes it.
    moved = enc({keys.ENV_STATE: env_state([poses[0], (0.25, -0.1, -1.2)]), keys.STATE_RAW: ee})
    assert not torch.allclose(out, moved)
    obs = ObservationEncoder(feature_dim=8, state_dim=7, goal_dim=8, n_obs_steps=2, dim=16, num_heads=2)
    assert obs(out, torch.randn(1, 2, 7), torch.randn(1, 8)).shape == (1, 2, 16)
    with pytest.raises(ValueError, match="layout"):
        ObjectTokenEncoder(CameraConfig(), layout="set")


def test_prompt_points_back_project_onto_the_table_and_vanish_for_the_null_goal():
    from upp.prompt import Prompt, null_goal

    enc = ObjectTokenEncoder(CameraConfig(), ee_relative_scale_m=0.1, goal_relative=True)
    assert enc.reads_goal and enc.num_features == OBJECT_TOKEN_FEATURES + 6
    xy = torch.tensor([[0.3, 0.1], [0.2, -0.2], [0.42, 0.25]])
    torch.testing.assert_close(enc.back_project(enc.project(xy)), xy, atol=1e-5, rtol=0)
    # A displacement prompt clicked on two table points gives those points back.
    w, h = 320, 240
    u = enc.project(xy[:2]) * torch.tensor([w, h])
    goal = Prompt("displacement", tuple(u[0].tolist()), tuple(u[1].tolist()), (w, h)).goal_vector()
    goals = torch.from_numpy(np.stack([goal, null_goal()]))
    p1, p2 = enc.prompt_points(goals)
    torch.testing.assert_close(p1[0], xy[0], atol=1e-4, rtol=0)
    torch.testing.assert_close(p2[0], xy[1], atol=1e-4, rtol=0)
    assert torch.all(p1[1] == 0) and torch.all(p2[1] == 0)
    # Features: object offsets from P1 and P2 / 0.1 m; zero for the null goal and without a goal.
    poses = env_state([(0.25, 0.0, 0.0)], batch=2)
    ee = torch.zeros(2, 2, keys.STATE_DIM)
    f = enc.object_features(poses, ee, goals)
    torch.testing.assert_close(f[0, 0, 0, -4:], torch.tensor([0.5, 1.0, -0.5, -2.0]), atol=1e-3, rtol=0)
    assert torch.all(f[1, ..., -4:] == 0)
    assert torch.all(enc.object_features(poses, ee, None)[..., -4:] == 0)
    with pytest.raises(ValueError, match="ee_relative_scale_m"):
        ObjectTokenEncoder(CameraConfig(), goal_relative=True)


def _grouping_goal(enc: ObjectTokenEncoder, a: tuple[float, float], b: tuple[float, float]) -> torch.Tensor:
    """The goal vector (1, 8) of a grouping prompt clicked on table points ``a`` and ``b``."""
    from upp.prompt import Prompt

    w, h = 320, 240
    u = enc.project(torch.tensor([a, b])) * torch.tensor([w, h])
    prompt = Prompt("grouping", tuple(u[0].tolist()), tuple(u[1].tolist()), (w, h))
    return torch.from_numpy(prompt.goal_vector())[None]


def test_prompt_slot_order_puts_the_clicked_blocks_first_whatever_the_env_order():
    """Four blocks in any env order, a grouping prompt on two of them: the features come out the
    same (the clicked block, then the other clicked block, then the rest by distance), for both
    observation steps; the env order gives the same features permuted."""
    torch.manual_seed(0)
    poses = [(0.20, -0.20, 0.1), (0.40, 0.20, 0.5), (0.30, 0.00, -0.3), (0.25, 0.10, 1.0)]
    kwargs = {"ee_relative_scale_m": 0.1, "goal_relative": True, "layout": "flat", "hidden_dim": 16}
    enc = ObjectTokenEncoder(CameraConfig(), **kwargs, slot_order="prompt")
    env_order = ObjectTokenEncoder(CameraConfig(), **kwargs)
    goal = _grouping_goal(enc, poses[2][:2], poses[0][:2])  # block 2 onto block 0
    ee = torch.zeros(1, 2, keys.STATE_DIM)
    feats = enc.object_features(env_state(poses), ee, goal)
    raw = env_order.object_features(env_state(poses), ee, goal)
    # block 2 (clicked first), block 0 (clicked second), then 3 (0.11 m from block 2), then 1; empty last.
    torch.testing.assert_close(feats, raw[:, :, [2, 0, 3, 1, 4, 5]])
    for perm in ([3, 1, 0, 2], [1, 2, 3, 0]):
        shuffled = enc.object_features(env_state([poses[i] for i in perm]), ee, goal)
        torch.testing.assert_close(shuffled, feats)
        torch.testing.assert_close(
            enc.tokens(env_state([poses[i] for i in perm]), {keys.STATE_RAW: ee}, goal),
            enc.tokens(env_state(poses), {keys.STATE_RAW: ee}, goal),
        )
    # The order is taken at the current (last) step and kept for the earlier one: a slot is one object.
    moving = env_state(poses)
    moving[0, 0, 8:10] = torch.tensor([0.21, -0.19])  # block 2 was elsewhere one step before
    f = enc.object_features(moving, ee, goal)
    torch.testing.assert_close(f[0, 0, 0, 1:3], (torch.tensor([0.21, -0.19]) - enc.ws_mid) / enc.ws_half)
    # Without a goal (goal-image conditioning) the env order stays.
    torch.testing.assert_close(
        enc.object_features(env_state(poses), ee, None), env_order.object_features(env_state(poses), ee, None)
    )


def test_prompt_slot_order_needs_the_prompt_points_and_a_known_name():
    with pytest.raises(ValueError, match="slot_order='prompt' needs goal_relative"):
        ObjectTokenEncoder(CameraConfig(), ee_relative_scale_m=0.1, slot_order="prompt")
    with pytest.raises(
        ValueError, match=r"slot_order must be one of \['env', 'prompt', 'episode'\], got 'nearest'"
    ):
        ObjectTokenEncoder(CameraConfig(), slot_order="nearest")


def test_a_prompt_ordered_policy_exports_and_keeps_its_order_in_torchscript():
    """The order is computed inside the traced graph (sort / gather), not frozen at the example's: the
    same blocks in another env order, and another prompt, give the eager encoder's tokens."""
    torch.manual_seed(0)
    enc = ObjectTokenEncoder(
        CameraConfig(),
        ee_relative_scale_m=0.1,
        goal_relative=True,
        layout="flat",
        hidden_dim=16,
        slot_order="prompt",
    ).eval()
    poses = [(0.20, -0.20, 0.1), (0.40, 0.20, 0.5), (0.30, 0.00, -0.3)]
    ee = torch.zeros(1, 2, keys.STATE_DIM)
    goal = _grouping_goal(enc, poses[1][:2], poses[0][:2])

    class Tokens(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.enc = enc

        def forward(self, state: torch.Tensor, ee_state: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
            return self.enc.tokens(state, {keys.STATE_RAW: ee_state}, g)

    run = Tokens().eval()
    with torch.no_grad():
        traced = torch.jit.trace(run, (env_state(poses), ee, goal), check_trace=False)
    other = [poses[2], poses[0], poses[1]]
    goal2 = _grouping_goal(enc, poses[2][:2], poses[1][:2])
    with torch.no_grad():
        for state, g in ((env_state(other), goal), (env_state(poses), goal2)):
            torch.testing.assert_close(traced(state, ee, g), run(state, ee, g))


def test_episode_slot_order_keeps_the_first_frames_order_while_the_blocks_move():
    """Singulation pushes the clicked block away from its neighbour: by the current step the
    neighbour is the block nearest P1, so "prompt" order swaps the slots; "episode" order, fixed at
    the episode's first frame, keeps the clicked block in slot 0."""
    from upp.prompt import Prompt

    kwargs = {"ee_relative_scale_m": 0.1, "goal_relative": True, "layout": "flat", "hidden_dim": 16}
    episode = ObjectTokenEncoder(CameraConfig(), **kwargs, slot_order="episode")
    current = ObjectTokenEncoder(CameraConfig(), **kwargs, slot_order="prompt")
    start = [(0.25, 0.05, 0.0), (0.30, 0.00, 0.0), (0.40, 0.20, 0.0)]  # block 1 is clicked
    u1 = episode.project(torch.tensor([start[1][:2]]))[0] * torch.tensor([320, 240])
    goal = torch.from_numpy(
        Prompt("singulation", tuple(u1.tolist()), (u1[0].item() + 50, u1[1].item()), (320, 240)).goal_vector()
    )[None]
    now = [start[0], (0.30, -0.12, 0.0), start[2]]  # block 1 pushed 12 cm away, block 0 nearest P1
    ee = torch.zeros(1, 2, keys.STATE_DIM)
    first = env_state(start)[:, 0]
    f_ep = episode.object_features(env_state(now), ee, goal, start_state=first)
    f_now = current.object_features(env_state(now), ee, goal)
    xy = lambda f: f[0, -1, 0, 1:3] * episode.ws_half + episode.ws_mid  # noqa: E731 slot 0's position
    torch.testing.assert_close(xy(f_ep), torch.tensor([0.30, -0.12]))
    torch.testing.assert_close(xy(f_now), torch.tensor([0.25, 0.05]))
    assert episode.episode_keys == (keys.ENV_STATE_START,) and current.episode_keys == ()
    with pytest.raises(
        ValueError, match=r"slot_order='episode' needs 'observation.environment_state.start' \(1, 24\)"
    ):
        episode.object_features(env_state(now), ee, goal)


def test_a_detector_refuses_episode_order():
    from upp.models.detected_encoder import DetectedObjectEncoder

    with pytest.raises(ValueError, match="a detector's slots have none"):
        DetectedObjectEncoder(
            camera=CameraConfig(),
            ee_relative_scale_m=0.1,
            goal_relative=True,
            layout="flat",
            slot_order="episode",
        )
