"""Overlays and the atomic mp4 writer."""

from __future__ import annotations

import av
import numpy as np
import pytest

from upp.prompt import Prompt
from upp.viz import (
    U1_RGB,
    U2_RGB,
    EpisodeVideoWriter,
    compose_frame,
    draw_finger_paths,
    draw_prompt,
    write_video,
)


def _blank(w: int = 320, h: int = 240) -> np.ndarray:
    return np.full((h, w, 3), 128, dtype=np.uint8)


def test_prompt_dots_are_drawn_at_u1_and_u2():
    img = _blank()
    out = draw_prompt(img, Prompt("displacement", (100.5, 60.5), (250.5, 180.5), (320, 240)))
    np.testing.assert_array_equal(out[60, 100], U1_RGB)
    np.testing.assert_array_equal(out[180, 250], U2_RGB)
    np.testing.assert_array_equal(img, _blank())  # the input is not modified
    assert (out != img).any(axis=2).sum() < 400  # small dots, not a repaint


def test_prompt_scales_to_the_image_it_is_drawn_on():
    out = draw_prompt(_blank(640, 480), Prompt("grouping", (100.5, 60.5), (250.5, 180.5), (320, 240)))
    np.testing.assert_array_equal(out[121, 201], U1_RGB)
    np.testing.assert_array_equal(out[361, 501], U2_RGB)


def test_singulation_draws_an_arrow_towards_u2():
    out = draw_prompt(_blank(), Prompt("singulation", (100.5, 100.5), (160.5, 100.5), (320, 240)))
    np.testing.assert_array_equal(out[100, 130], U2_RGB)  # on the shaft
    np.testing.assert_array_equal(out[100, 100], U1_RGB)


def test_finger_paths_use_cold_left_and_warm_right():
    left = np.array([[20.5, 20.5], [120.5, 20.5]])
    right = np.array([[20.5, 200.5], [120.5, 200.5]])
    out = draw_finger_paths(_blank(), left, right).astype(int)
    assert out[20, 70, 2] > out[20, 70, 0]  # blue-ish
    assert out[200, 70, 0] > out[200, 70, 2]  # red-ish
    with pytest.raises(ValueError, match=r"\(T, 2\)"):
        draw_finger_paths(_blank(), np.zeros((3, 3)), right)


def test_compose_frame_puts_the_wrist_view_beside_the_table_view():
    frame = compose_frame(
        _blank(), np.zeros((240, 320, 3), np.uint8), Prompt("grouping", (5, 5), (9, 9), (320, 240))
    )
    assert frame.shape == (240, 640, 3) and (frame[:, 320:] == 0).all()


def test_video_round_trip(tmp_path):
    frames = [np.full((240, 320, 3), 20 * k, dtype=np.uint8) for k in range(6)]
    path = write_video(tmp_path / "ep.mp4", frames, fps=10)
    assert path.exists() and not (tmp_path / "ep.mp4.tmp").exists()
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        assert s.codec_context.name == "h264" and s.codec_context.pix_fmt == "yuv420p"
        decoded = [f.to_ndarray(format="rgb24") for f in c.decode(s)]
        times = [float(f.time) for f in av.open(str(path)).decode(video=0)]
    assert len(decoded) == 6 and decoded[0].shape == (240, 320, 3)
    for k, img in enumerate(decoded):
        assert abs(float(img.mean()) - 20 * k) < 3
    np.testing.assert_allclose(times, np.arange(6) / 10, atol=1e-3)


def test_interrupted_video_leaves_no_file(tmp_path):
    path = tmp_path / "ep.mp4"
    with pytest.raises(RuntimeError), EpisodeVideoWriter(path) as w:
        w.add(_blank())
        raise RuntimeError("interrupted")
    assert not path.exists() and not (tmp_path / "ep.mp4.tmp").exists()
    with pytest.raises(ValueError, match="even"):
        EpisodeVideoWriter(path).add(np.zeros((241, 320, 3), np.uint8))
