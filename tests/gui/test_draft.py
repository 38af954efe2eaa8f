"""The prompt being clicked: display pixels -> the policy's pixels by the one resize rule, what
the page draws, and the messages bad clicks and runs get (no browser: these are the worker's rules)."""

from __future__ import annotations

import numpy as np
import pytest

from upp.gui.display import display_size
from upp.gui.draft import PromptDraft
from upp.gui.episode import RunSettings
from upp.prompt import Prompt, resize_pixel
from upp.viz import draw_prompt, draw_u1

PAGE = (640, 480)
POLICY = (128, 96)


def test_resize_pixel_is_what_prompt_resized_does():
    p = Prompt("grouping", (243.0, 58.859375), (639.5, 480.0), PAGE)
    q = p.resized(POLICY)
    assert q.u1 == resize_pixel(p.u1, PAGE, POLICY) == (243.0 * (128 / 640), 58.859375 * (96 / 480))
    assert q.u2 == (639.5 * 0.2, 96.0)  # the bottom edge stays on the image
    assert resize_pixel((0.0, 0.0), PAGE, POLICY) == (0.0, 0.0)  # (0, 0) is the top-left corner


def test_clicks_become_the_prompt_on_the_policy_image():
    d = PromptDraft(PAGE, "grouping")
    assert d.click(243.0, 58.859375, PAGE) == "u1"
    assert d.click(315.0, 121.859375, PAGE) == "u2"
    p = d.prompt(POLICY)
    assert p == Prompt("grouping", (243.0, 58.859375), (315.0, 121.859375), PAGE).resized(POLICY)
    assert p.image_size == POLICY and p.u1 == (243.0 * (128 / 640), 58.859375 * (96 / 480))


def test_bad_clicks_are_refused_with_the_reason():
    d = PromptDraft(PAGE, "displacement")
    with pytest.raises(
        ValueError, match=r"click outside the table image: u1=\(-3.0, 10.0\) lies outside the 640x480"
    ):
        d.click(-3.0, 10.0, PAGE)
    with pytest.raises(ValueError, match="click was made on a 320x240 image"):
        d.click(10.0, 10.0, (320, 240))
    with pytest.raises(
        ValueError, match=r"run needs a prompt: click u1 \(the object to push\), u2 \(the table point"
    ):
        d.prompt(POLICY)
    d.click(10.0, 10.0, PAGE)
    with pytest.raises(ValueError, match=r"click u2 \(the table point to push it to\)"):
        d.prompt(POLICY)
    d.click(20.0, 10.0, PAGE)
    with pytest.raises(ValueError, match="u1 and u2 are both set"):
        d.click(30.0, 10.0, PAGE)
    assert d.points == [(10.0, 10.0), (20.0, 10.0)]
    d.undo()
    assert d.points == [(10.0, 10.0)]
    with pytest.raises(ValueError, match="singulation prompt needs distinct points"):
        PromptDraft(PAGE, "singulation", [(10.0, 10.0)]).click(10.0, 10.0, PAGE)
    d.click(10.0, 10.0, PAGE)  # coincident points: fine for displacement, not for singulation
    with pytest.raises(ValueError, match="singulation prompt needs distinct points"):
        d.set_task("singulation")
    assert d.task == "displacement"
    d.clear()
    d.undo()  # nothing to undo: no error
    assert d.points == []


def test_the_overlay_is_upp_viz_drawing():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    d = PromptDraft(PAGE, "singulation")
    assert np.array_equal(d.overlay(img), img)
    d.click(100.25, 200.5, PAGE)
    one = d.overlay(img)
    assert np.array_equal(one, draw_u1(img, (100.25, 200.5), PAGE))
    d.click(500.0, 50.0, PAGE)
    assert np.array_equal(
        d.overlay(img), draw_prompt(img, Prompt("singulation", (100.25, 200.5), (500.0, 50.0), PAGE))
    )
    # u1 alone is drawn as draw_prompt draws it: the same pixels around u1, nothing elsewhere.
    far = draw_prompt(img, Prompt("displacement", (100.25, 200.5), (600.0, 40.0), PAGE))
    near = (slice(170, 230), slice(70, 130))
    assert np.array_equal(one[near], far[near])
    changed = np.argwhere((one != img).any(axis=2))
    assert np.abs(changed - [200.5, 100.25]).max() < 20
    # On a smaller image the point moves with the resize.
    small = draw_u1(img[:96, :128], (100.25, 200.5), PAGE)
    assert np.array_equal(small, draw_u1(img[:96, :128], resize_pixel((100.25, 200.5), PAGE, POLICY), POLICY))
    assert not np.array_equal(small, img[:96, :128])


def test_display_size_keeps_the_aspect_ratio_exactly():
    assert display_size(POLICY, 480) == PAGE
    assert display_size((320, 240), 480) == PAGE
    with pytest.raises(ValueError, match=r"display_height_px=500 must .* \(a multiple of 3 keeps"):
        display_size((128, 96), 500)


def test_run_settings_name_the_bad_value():
    defaults = RunSettings(max_steps=30)
    s = RunSettings.parse({"cfg_scale": 3, "t_exec": 4, "max_steps": None, "speed": ""}, defaults)
    assert s == RunSettings(cfg_scale=3.0, t_exec=4, max_steps=30, speed=1.0)
    with pytest.raises(ValueError, match="T_exec must be an integer >= 1, got 0"):
        RunSettings.parse({"t_exec": 0}, defaults)
    with pytest.raises(ValueError, match=r"speed must be .* >= 0.0, got -1"):
        RunSettings.parse({"speed": -1}, defaults)
    with pytest.raises(ValueError, match="cfg_scale must be a finite"):
        RunSettings.parse({"cfg_scale": float("nan")}, defaults)
