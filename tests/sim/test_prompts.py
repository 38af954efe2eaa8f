"""Prompt samplers name the intended objects and goals; resolution reads them back."""

from __future__ import annotations

import numpy as np
import pytest

from upp.prompt import Prompt
from upp.sim import (
    EnvConfig,
    PromptSampler,
    PromptSamplerConfig,
    PushEnv,
    TaskSpec,
    resolve_prompt,
    scene_sampler,
)

SETTINGS = ["table1/displacement", "table1/grouping", "table1/singulation", "table2/grouping_5"]


@pytest.mark.parametrize("kind", ["human", "vlm"])
def test_sampled_prompts_resolve_to_the_intended_task(env: PushEnv, kind: str):
    for name in SETTINGS:
        sampler = scene_sampler(name, EnvConfig(), "eval")
        for seed in range(4):
            scene = sampler.sample(seed)
            _, info = env.reset(seed=seed, options={"scene": scene, "prompt_kind": kind})
            intended, resolved = scene.task, info["task"]
            assert resolved.source_index == intended.source_index
            if intended.task == "grouping":
                assert resolved.target_index == intended.target_index
            elif intended.task == "displacement":
                assert np.linalg.norm(np.subtract(resolved.goal_xy_m, intended.goal_xy_m)) < 0.015
            else:
                cos = float(np.dot(resolved.direction_xy, intended.direction_xy))
                assert cos > np.cos(np.radians(10))


def test_human_clicks_are_nearer_the_centroid_than_vlm_clicks(env: PushEnv):
    scene = scene_sampler("table1/displacement", EnvConfig(), "eval").sample(0)
    env.reset(seed=0, options={"scene": scene})
    seg, cam = env.initial_segmentation, env.table_camera
    rows, cols = np.nonzero(seg == 0)
    centre = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
    rng = np.random.default_rng(0)
    dist = {}
    for kind in ("human", "vlm"):
        s = PromptSampler(PromptSamplerConfig(kind=kind))
        us = np.array([s.object_pixel(seg, 0, rng) for _ in range(200)])
        assert all(seg[int(v), int(u)] == 0 for u, v in us)  # every click is on the object
        dist[kind] = np.linalg.norm(us - centre, axis=1).mean()
    assert dist["human"] < 3.5 < dist["vlm"]
    task = TaskSpec("displacement", 0, goal_xy_m=(0.40, -0.2))
    p = PromptSampler().sample(task, seg, cam, rng)
    assert p.image_size == (320, 240) and resolve_prompt(p, seg, cam).source_index == 0


def test_unpromptable_objects_are_errors():
    seg = np.full((240, 320), -1, dtype=np.int16)
    seg[10:12, 10:12] = 0  # 4 visible pixels
    with pytest.raises(ValueError, match="min_visible_px"):
        PromptSampler().object_pixel(seg, 0, np.random.default_rng(0))


def test_grouping_a_block_with_itself_is_an_error(env: PushEnv):
    env.reset(seed=0)
    seg = env.initial_segmentation
    rows, cols = np.nonzero(seg == 0)
    u = (cols[0] + 0.5, rows[0] + 0.5)
    with pytest.raises(ValueError, match="other than the source"):
        resolve_prompt(Prompt("grouping", u, u, (320, 240)), seg, env.table_camera)


def test_click_noise_never_carries_a_table_click_off_the_image(env: PushEnv):
    """Issue 18: with ``env.prompt.noise_px=4`` the click on a goal near the image border fell off
    the image and stopped the evaluation (table2/displacement_3, eval seed 23)."""
    scene = scene_sampler("table2/displacement_3", EnvConfig(), "eval").sample(23)
    noisy = PushEnv(EnvConfig(prompt=PromptSamplerConfig(noise_px=4)))
    try:
        _, info = noisy.reset(seed=23, options={"scene": scene})
    finally:
        noisy.close()
    assert np.linalg.norm(np.subtract(info["task"].goal_xy_m, scene.task.goal_xy_m)) < 0.02
    env.reset(seed=0)
    cam, rng = env.table_camera, np.random.default_rng(0)
    near_border = cam.pixel_to_table(np.array([2.0, 120.0]))
    sampler = PromptSampler(PromptSamplerConfig(noise_px=50.0))
    clicks = np.array([sampler.table_pixel(cam, near_border, rng) for _ in range(100)])
    assert np.all((clicks >= 0) & (clicks <= [320, 240]))
    assert np.any(clicks[:, 0] == 0.0)  # clipped, not redrawn
    with pytest.raises(ValueError, match="outside the table camera's image"):
        sampler.table_pixel(cam, cam.pixel_to_table(np.array([-5.0, 120.0])), rng)
    refused = 0
    for _ in range(20):  # clip=False (singulation: clipping would turn the direction) raises instead
        try:
            sampler.table_pixel(cam, near_border, rng, clip=False)
        except ValueError:
            refused += 1
    assert refused > 0
