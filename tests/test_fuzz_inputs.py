"""Seeded, bounded fuzz of the user-facing inputs: ``Prompt`` and ``PushEnv.reset``.

Every input is either accepted with finite, in-range results or refused with a ValueError that
says something; no other exception escapes. Values are drawn (fixed seed) from a mix of NaN,
infinities, huge, negative, zero, tiny and in-range numbers and wrong types.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
import pytest

from upp.prompt import GOAL_DIM, TASKS, Prompt
from upp.sim import EnvConfig, PushEnv

N_PROMPTS = 1200
N_RESETS = 150
SIZES: list[Any] = [  # the first four are valid
    (320, 240),
    (64, 48),
    (1, 1),
    (np.int64(640), np.int32(480)),
    (0, 240),
    (-320, 240),
    (320.0, 240.0),
    (True, 240),
    (2**20, 240),
    (65536, 65536),
    (320,),
    (320, 240, 3),
    "320x240",
    None,
    [320, 240],
]
BAD_SCALARS: list[Any] = [
    math.nan,
    math.inf,
    -math.inf,
    1e9,
    1e308,
    -1e308,
    -1.0,
    -1e-12,
    0.0,
    5e-324,
    1e-300,
    "10",
    None,
    True,
    [1.0],
    np.float32(3.5),
    7,
    10**400,
    complex(1, 1),
]
BAD_PIXELS: list[Any] = [None, "12", (1.0,), (1.0, 2.0, 3.0), [[1.0, 2.0]], {1.0, 2.0}, np.zeros(3), {"x": 1}]
TASK_NAMES: list[Any] = [*TASKS, "null", "push", "", "Grouping", None, 3, ["grouping"]]


def pick(rng: np.random.Generator, pool: list[Any]) -> Any:
    return pool[int(rng.integers(len(pool)))]


def fuzz_scalar(rng: np.random.Generator, side: float) -> Any:
    """Mostly in range (the interior or on the border), else a bad or odd value."""
    r = rng.random()
    if r < 0.75:
        return float(rng.uniform(0.0, side))
    if r < 0.85:
        return pick(rng, [0.0, float(side), float(side) + 1e-9, float(side) - 1e-9, side])
    return pick(rng, BAD_SCALARS)


def fuzz_pixel(rng: np.random.Generator, size: tuple[float, float]) -> Any:
    r = rng.random()
    if r < 0.05:
        return pick(rng, BAD_PIXELS)
    pair = (fuzz_scalar(rng, size[0]), fuzz_scalar(rng, size[1]))
    return np.array(pair) if r < 0.15 and all(isinstance(v, float) for v in pair) else pair


def _nominal(size: Any) -> tuple[float, float]:
    """Side lengths to draw in-range pixels for (whatever the size is)."""
    try:
        w, h = float(size[0]), float(size[1])
        return (w, h) if math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0 else (320.0, 240.0)
    except (TypeError, ValueError, IndexError, KeyError, OverflowError):
        return (320.0, 240.0)


def refused_or_value(fn: Callable[[], Any]) -> Any:
    """``fn()``, or None when it raised a ValueError with a message (other errors propagate)."""
    try:
        return fn()
    except ValueError as err:
        assert str(err).strip(), f"empty ValueError message from {fn}"
        return None


def check_goal_vector(p: Prompt) -> None:
    g = p.goal_vector()
    assert g.shape == (GOAL_DIM,) and g.dtype == np.float32 and np.all(np.isfinite(g)), (p, g)
    onehot = np.zeros(4, np.float32)
    onehot[1 + TASKS.index(p.task)] = 1.0
    np.testing.assert_array_equal(g[:4], onehot)
    assert np.all((g[4:6] >= 0) & (g[4:6] <= 1)), (p, g)
    if p.task == "singulation":
        assert abs(float(np.hypot(g[6], g[7])) - 1.0) < 1e-5, (p, g)
    else:
        assert np.all((g[6:8] >= 0) & (g[6:8] <= 1)), (p, g)


def _derived(rng: np.random.Generator, p: Prompt) -> list[Callable[[], Prompt]]:
    """Prompts made from an accepted one: its goal vector read back, a resize and a random crop."""
    w, h = p.image_size
    size = (int(rng.integers(1, 2000)), int(rng.integers(1, 2000)))
    crop = (
        int(rng.integers(0, w)),
        int(rng.integers(0, h)),
        int(rng.integers(1, w + 1)),
        int(rng.integers(1, h + 1)),
    )
    return [
        partial(Prompt.from_goal_vector, p.goal_vector(), p.image_size),
        partial(p.resized, size),
        partial(p.cropped, *crop),
    ]


def test_prompt_fuzz():
    rng = np.random.default_rng(20240518)
    accepted = 0
    for _ in range(N_PROMPTS):
        size = pick(rng, SIZES[:4] if rng.random() < 0.6 else SIZES)
        nominal = _nominal(size)
        task = pick(rng, list(TASKS) if rng.random() < 0.6 else TASK_NAMES)
        u1, u2 = fuzz_pixel(rng, nominal), fuzz_pixel(rng, nominal)
        p = refused_or_value(partial(Prompt, task, u1, u2, size))
        if p is None:
            continue
        accepted += 1
        w, h = p.image_size
        assert 0 <= p.u1[0] <= w and 0 <= p.u1[1] <= h and 0 <= p.u2[0] <= w and 0 <= p.u2[1] <= h
        check_goal_vector(p)
        for make in _derived(rng, p):
            q = refused_or_value(make)
            if q is not None:
                check_goal_vector(q)
    assert 0.15 * N_PROMPTS < accepted < 0.85 * N_PROMPTS  # both paths are exercised


@pytest.fixture(scope="module")
def env():
    e = PushEnv(EnvConfig())
    yield e
    e.close()


SEEDS: list[Any] = [None, 0, 7, 2**31 - 1, 2**70, -1, 2.5, "3", True, np.int64(5), math.nan, [1]]
KINDS: list[Any] = ["human", "vlm", "gpt", "", None, 1, ["vlm"]]


def fuzz_reset_args(rng: np.random.Generator, last: tuple[Any, Prompt] | None) -> tuple[Any, Any]:
    """(seed, options) for one reset; ``last`` is the (scene, prompt) of the last accepted reset."""
    seed = pick(rng, SEEDS) if rng.random() < 0.3 else int(rng.integers(0, 10**6))
    r = rng.random()
    if r < 0.25:
        return seed, pick(rng, [None, {}, {"prompt_kind": pick(rng, KINDS)}])
    if r < 0.35:
        return seed, pick(rng, [[("prompt_kind", "vlm")], "human", {"bogus": 1}, {"scene": "table1"}, 3])
    if last is None:
        return seed, {"prompt": pick(rng, [(1.0, 2.0), "displacement", 0])}
    # A prompt on the last scene: its own u1 (on the source object) or a random one, and a random u2,
    # often in the image's top-right corner, which looks past the table's near edge.
    scene, p = last
    w, h = p.image_size
    u1 = p.u1 if rng.random() < 0.7 else (float(rng.uniform(0, w)), float(rng.uniform(0, h)))
    corner = rng.random() < 0.3
    u2 = (float(rng.uniform(0.85 * w if corner else 0, w)), float(rng.uniform(0, 0.15 * h if corner else h)))
    prompt = refused_or_value(partial(Prompt, pick(rng, list(TASKS)), u1, u2, (w, h)))
    return seed, {"scene": scene, "prompt": prompt if prompt is not None else p}


def check_episode(env: PushEnv, obs: dict[str, np.ndarray]) -> None:
    cfg = env.config
    (x0, x1), (y0, y1) = cfg.table_x_m, cfg.table_y_m
    for value in obs.values():
        assert np.all(np.isfinite(value))
    poses = env.object_poses()
    assert np.all(np.isfinite(poses))
    assert np.all((poses[:, 0] >= x0) & (poses[:, 0] <= x1) & (poses[:, 1] >= y0) & (poses[:, 1] <= y1))
    task = env.task
    if task.task == "displacement":
        gx, gy = task.goal_xy_m
        assert math.isfinite(gx) and math.isfinite(gy) and x0 <= gx <= x1 and y0 <= gy <= y1, task
    elif task.task == "singulation":
        assert np.all(np.isfinite(task.direction_xy)) and np.linalg.norm(task.direction_xy) > 0
    w, h = cfg.image_size
    p = env.prompt
    assert p.image_size == (w, h) and 0 <= p.u1[0] <= w and 0 <= p.u2[1] <= h
    check_goal_vector(p)


def test_env_reset_fuzz(env: PushEnv):
    rng = np.random.default_rng(7)
    last: tuple[Any, Prompt] | None = None
    accepted = 0
    for _ in range(N_RESETS):
        seed, options = fuzz_reset_args(rng, last)
        out = refused_or_value(partial(env.reset, seed=seed, options=options))
        if out is None:
            with pytest.raises(RuntimeError, match="reset"):  # a refused reset leaves no episode behind
                _ = env.task
            continue
        accepted += 1
        check_episode(env, out[0])
        last = (env.scene, env.prompt)
    assert accepted > 0.2 * N_RESETS
