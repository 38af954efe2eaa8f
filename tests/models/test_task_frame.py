"""The task frame (``upp.models.task_frame``, ``Policy(action_frame="task")``): analytic round trips
and the invariance it exists for: a scene turned and shifted on the table, with its prompt clicked
on the turned scene, gives the policy the same task-frame inputs and training targets."""

from __future__ import annotations

import math

import pytest
import torch

from tests.models.tiny import synthetic_batch, tiny_policy
from upp import keys
from upp.models.task_frame import (
    chunk_into,
    chunk_out,
    frame_from_points,
    pose_into,
    quat_yaw,
    rotate_into,
    rotate_out,
    task_frame_stats,
)


def _poses(xy: torch.Tensor, yaw: torch.Tensor, z: float = 0.02) -> torch.Tensor:
    zero = torch.zeros_like(yaw)
    quat = torch.stack([torch.cos(yaw / 2), zero, zero, torch.sin(yaw / 2)], dim=-1)
    return torch.cat([xy, torch.full_like(yaw, z)[..., None], quat], dim=-1)


def _wrap_pi(angle: torch.Tensor) -> torch.Tensor:
    """Angles modulo pi, in [-pi/2, pi/2)."""
    return torch.remainder(angle + math.pi / 2, math.pi) - math.pi / 2


def test_frame_axes_rotation_and_degenerate_points():
    p1 = torch.tensor([[0.3, 0.1], [0.2, -0.1], [0.25, 0.0]])
    p2 = torch.tensor([[0.3, 0.3], [0.1, -0.1], [0.25, 0.0]])  # +y, -x, coincident
    frame = frame_from_points(p1, p2)
    torch.testing.assert_close(frame[:, :2], p1)
    torch.testing.assert_close(frame[:, 2:], torch.tensor([[0.0, 1.0], [-1.0, 0.0], [1.0, 0.0]]))
    # P2 lies on the frame's +x axis, at its distance.
    local = rotate_into(p2 - p1, frame)
    torch.testing.assert_close(local, torch.tensor([[0.2, 0.0], [0.1, 0.0], [0.0, 0.0]]), atol=1e-7, rtol=0)
    vec = torch.randn(3, 5, 2)
    torch.testing.assert_close(rotate_out(rotate_into(vec, frame), frame), vec)
    # An EE at P1 looking along the frame's x axis (or against it: the jaw's pi symmetry) sits at
    # the frame's origin with zero local yaw.
    phi = torch.tensor([math.pi / 2, math.pi, 0.0])
    for yaw in (phi, phi + math.pi):
        local = pose_into(_poses(p1, yaw)[:, None], frame)[:, 0]
        expect = torch.tensor([[0.0, 0.0, 0.02, 1.0, 0.0, 0.0, 0.0]]).expand(3, 7)
        torch.testing.assert_close(local, expect, atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="p1 and p2"):
        frame_from_points(p1, p2[:2])


def test_chunk_round_trip_keeps_positions_and_continuous_yaw():
    gen = torch.Generator().manual_seed(0)
    b, t = 4, 16
    frame = frame_from_points(torch.rand(b, 2, generator=gen), torch.rand(b, 2, generator=gen))
    now_yaw = (torch.rand(b, generator=gen) * 2 - 1) * 2.0
    now = _poses(torch.rand(b, 2, generator=gen), now_yaw)
    # A chunk whose yaw turns smoothly from the current one (< pi/2 per step), as a pusher's does.
    yaw = now_yaw[:, None] + torch.cumsum(torch.full((b, t), 0.12), dim=1) * torch.sign(
        torch.randn(b, 1, generator=gen)
    )
    actions = _poses(now[:, None, :2] + 0.01 * torch.randn(b, t, 2, generator=gen).cumsum(1), yaw)
    local = chunk_into(actions, now, frame)
    assert local.shape == (b, t, 7)
    torch.testing.assert_close(local[..., 4:6], torch.zeros(b, t, 2))
    torch.testing.assert_close(local[..., 3] ** 2 + local[..., 6] ** 2, torch.ones(b, t))
    back = chunk_out(local, now, frame)
    torch.testing.assert_close(back[..., :3], actions[..., :3], atol=1e-6, rtol=0)
    torch.testing.assert_close(quat_yaw(back), yaw, atol=1e-5, rtol=0)  # the same branch, not only mod pi
    # The jaw's pi symmetry: a chunk turned by pi has the same task-frame form.
    flipped = _poses(actions[..., :2], yaw + math.pi)
    torch.testing.assert_close(chunk_into(flipped, now, frame), local, atol=1e-6, rtol=0)


def test_stats_hold_every_rotation():
    stats = {
        "min": torch.tensor([-0.1, -0.2, 0.0, 0.5, -0.01, -0.01, -0.8]),
        "max": torch.tensor([0.15, 0.1, 0.01, 1.0, 0.01, 0.01, 0.8]),
    }
    out = task_frame_stats(stats, about_origin=True)
    reach = math.hypot(0.15, 0.2)
    torch.testing.assert_close(out["min"][:2], torch.full((2,), -reach))
    torch.testing.assert_close(out["max"][[3, 6]], torch.ones(2))
    assert out["min"][2] == 0.0 and out["max"][2] == pytest.approx(0.01)
    box = task_frame_stats(stats, about_origin=False)
    assert box["max"][0] == pytest.approx(math.hypot(0.25, 0.3))


def _turned(
    batch: dict[str, torch.Tensor], angle: float, shift: tuple[float, float]
) -> dict[str, torch.Tensor]:
    """The batch's scene turned by ``angle`` about the workspace centre and shifted by ``shift``."""
    c, s = math.cos(angle), math.sin(angle)
    rot = torch.tensor([[c, -s], [s, c]])
    centre = torch.tensor([0.3, 0.0])
    move = lambda xy: (xy - centre) @ rot.T + centre + torch.tensor(shift)  # noqa: E731
    out = dict(batch)
    for key in (keys.STATE, keys.ACTION):
        pose = batch[key]
        out[key] = _poses(move(pose[..., :2]), quat_yaw(pose) + angle, z=0.0)
        out[key][..., 2] = pose[..., 2]
    env = batch[keys.ENV_STATE].reshape(*batch[keys.ENV_STATE].shape[:2], keys.MAX_OBJECTS, 4).clone()
    present = env[..., 3:4]
    env[..., :2] = move(env[..., :2]) * present
    env[..., 2:3] = (env[..., 2:3] + angle) * present
    out[keys.ENV_STATE] = env.flatten(2)
    return out


def test_turned_scene_gives_the_same_task_frame_inputs_and_targets():
    policy = tiny_policy(encoder="objects_flat", action_frame="task")
    enc = policy.encoder
    gen = torch.Generator().manual_seed(3)
    batch = synthetic_batch(3)
    batch[keys.ENV_STATE] = enc.example_raw_inputs(3, 2, gen)[keys.ENV_STATE]

    angle, shift = 0.7, (0.02, -0.03)
    turned = _turned(batch, angle, shift)
    # Displacement prompts clicked on each scene: u1 on the first object, u2 at a point beside it
    # (turned with the scene).
    obj0 = batch[keys.ENV_STATE][:, -1, :2]
    goal_pt = obj0 + torch.tensor([0.06, 0.02])
    turned_obj0 = turned[keys.ENV_STATE][:, -1, :2]
    c, s = math.cos(angle), math.sin(angle)
    turned_goal = turned_obj0 + torch.tensor([[0.06 * c - 0.02 * s, 0.06 * s + 0.02 * c]])
    for b_, p1, p2 in ((batch, obj0, goal_pt), (turned, turned_obj0, turned_goal)):
        goal = torch.zeros(3, 8)
        goal[:, 1] = 1.0  # displacement
        goal[:, 4:6], goal[:, 6:8] = enc.project(p1), enc.project(p2)
        b_[keys.GOAL] = goal
    a, t = policy._prepare(batch), policy._prepare(turned)
    torch.testing.assert_close(a[keys.STATE], t[keys.STATE], atol=2e-5, rtol=0)
    torch.testing.assert_close(a[keys.ACTION], t[keys.ACTION], atol=2e-5, rtol=0)
    fa = enc.object_features(batch[keys.ENV_STATE], a[keys.STATE_RAW], batch[keys.GOAL], a[keys.TASK_FRAME])
    ft = enc.object_features(turned[keys.ENV_STATE], t[keys.STATE_RAW], turned[keys.GOAL], t[keys.TASK_FRAME])
    # present, orientation, EE offsets and prompt-point offsets are the task's; the workspace
    # position and projection (features 1, 2, 5, 6) are the world's.
    task_features = [0, 3, 4, 7, 8, 9, 10, 11, 12]
    torch.testing.assert_close(fa[..., task_features], ft[..., task_features], atol=2e-4, rtol=0)
    assert not torch.allclose(fa[..., 1:3], ft[..., 1:3])
    # Decoding a target gives the world chunk back (positions exactly, yaw modulo pi).
    back = policy.decode_actions(t[keys.ACTION], turned)
    torch.testing.assert_close(back[..., :3], turned[keys.ACTION][..., :3], atol=1e-5, rtol=0)
    diff = _wrap_pi(quat_yaw(back) - quat_yaw(turned[keys.ACTION]))
    torch.testing.assert_close(diff, torch.zeros_like(diff), atol=1e-4, rtol=0)


def test_task_frame_needs_a_prompt_and_an_object_encoder():
    with pytest.raises(ValueError, match="action_frame='task'"):
        tiny_policy(encoder="cnn", action_frame="task")
    with pytest.raises(ValueError, match="action_frame='task'"):
        tiny_policy(conditioning="none", encoder="objects_flat", action_frame="task")


def test_task_frame_policy_predicts_world_chunks():
    policy = tiny_policy(encoder="objects_flat", action_frame="task").eval()
    batch = synthetic_batch(2)
    chunk = policy.predict_chunk(batch, torch.randn(2, 16, 7, generator=torch.Generator().manual_seed(0)))
    assert chunk.shape == (2, 16, 7) and torch.isfinite(chunk).all()
    torch.testing.assert_close(chunk[..., 3:].norm(dim=-1), torch.ones(2, 16))  # unit quaternions
    loss, _ = policy.train()(batch)
    assert torch.isfinite(loss)


def test_singulation_point_lies_along_the_clicked_pixel_direction():
    from upp.camera import CameraConfig
    from upp.models.object_encoder import ObjectTokenEncoder

    camera = CameraConfig()
    w, h = camera.ref_width_px, camera.ref_height_px
    direction = torch.tensor([0.6, 0.8])  # unit, in pixels (upp.prompt's goal vector)
    goal = torch.zeros(1, 8)
    goal[0, 3] = 1.0  # singulation
    goal[0, 4:6] = torch.tensor([0.5, 0.5])
    goal[0, 6:8] = direction
    for pixel_direction, parallel in ((True, True), (False, False)):
        enc = ObjectTokenEncoder(
            camera, ee_relative_scale_m=0.1, goal_relative=True, pixel_direction=pixel_direction
        )
        _, p2 = enc.prompt_points(goal)
        step_px = (enc.project(p2) - goal[:, 4:6]) * torch.tensor([w, h])
        cosine = float(torch.nn.functional.cosine_similarity(step_px, direction[None]))
        assert (cosine > 1 - 1e-5) == parallel, (pixel_direction, cosine)
