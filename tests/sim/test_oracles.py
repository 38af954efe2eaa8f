"""Obj(I0, u) and Pos(I0, u) on rendered scenes."""

from __future__ import annotations

import numpy as np
import pytest

from upp.sim import ObjectSpec, PushEnv, SceneSpec, TaskSpec, obj_oracle
from upp.sim.oracles import pixel_index

OBJECTS = (ObjectSpec(0.30, 0.0, 0.4), ObjectSpec(0.38, 0.12, -1.1), ObjectSpec(0.25, -0.12, 2.0))


@pytest.fixture(scope="module")
def three_blocks(env: PushEnv) -> PushEnv:
    scene = SceneSpec(OBJECTS, TaskSpec("grouping", 0, target_index=1), ee_start_xy_m=(0.17, 0.25))
    env.reset(seed=0, options={"scene": scene})
    return env


def test_obj_at_each_projected_centroid(three_blocks: PushEnv):
    env = three_blocks
    for i, o in enumerate(OBJECTS):
        top_centre = np.array([o.x_m, o.y_m, o.size_m[2]])
        assert env.obj(env.table_camera.project(top_centre)) == i
        # The visible centroid of the mask is on the object too.
        rows, cols = np.nonzero(env.initial_segmentation == i)
        assert env.obj((cols.mean() + 0.5, rows.mean() + 0.5)) == i


def test_obj_is_none_on_bare_table(three_blocks: PushEnv):
    env = three_blocks
    for xy in [(0.42, -0.20), (0.20, 0.10), (0.45, 0.0)]:
        u = env.table_camera.project(np.array([*xy, 0.0]))
        assert env.obj(u) is None


def test_pos_returns_the_table_point_under_the_pixel(three_blocks: PushEnv):
    env = three_blocks
    for xy in [(0.42, -0.20), (0.20, 0.10), (0.33, 0.05)]:
        u = env.table_camera.project(np.array([*xy, 0.0]))
        np.testing.assert_allclose(env.pos(u), xy, atol=1e-9)


def test_pixel_lookup_uses_continuous_coordinates():
    seg = np.full((4, 6), -1, dtype=np.int16)
    seg[2, 3] = 7
    assert obj_oracle(seg, (3.0, 2.0)) == 7
    assert obj_oracle(seg, (3.99, 2.99)) == 7
    assert obj_oracle(seg, (4.0, 2.5)) is None
    with pytest.raises(ValueError, match="outside"):
        pixel_index((6.0, 1.0), 6, 4)
    with pytest.raises(ValueError, match="finite"):
        obj_oracle(seg, (float("nan"), 1.0))
