import numpy as np
import pytest

from upp.prompt import GOAL_DIM, TASKS, Prompt, null_goal, task_index


def test_goal_vector_layout_displacement_and_grouping():
    for task in ("displacement", "grouping"):
        g = Prompt(task, (80.0, 60.0), (240.0, 180.0), (320, 240)).goal_vector()
        assert g.shape == (GOAL_DIM,) and g.dtype == np.float32
        onehot = np.zeros(4)
        onehot[1 + TASKS.index(task)] = 1
        np.testing.assert_array_equal(g[:4], onehot)
        np.testing.assert_allclose(g[4:], [0.25, 0.25, 0.75, 0.75])


def test_goal_vector_singulation_is_unit_direction_in_pixels():
    g = Prompt("singulation", (100.0, 100.0), (130.0, 140.0), (320, 240)).goal_vector()
    np.testing.assert_array_equal(g[:4], [0, 0, 0, 1])
    np.testing.assert_allclose(g[4:6], [100 / 320, 100 / 240])
    np.testing.assert_allclose(g[6:], [0.6, 0.8], atol=1e-7)


def test_coincident_singulation_points_are_an_error_not_nan():
    with pytest.raises(ValueError, match="distinct points"):
        Prompt("singulation", (10.0, 10.0), (10.0, 10.0), (320, 240))


def test_bad_inputs_name_the_value():
    with pytest.raises(ValueError, match="'push'"):
        Prompt("push", (1.0, 1.0), (2.0, 2.0), (320, 240))
    with pytest.raises(ValueError, match="finite"):
        Prompt("grouping", (float("nan"), 1.0), (2.0, 2.0), (320, 240))
    with pytest.raises(ValueError, match="image_size"):
        Prompt("grouping", (1.0, 1.0), (2.0, 2.0), (0, 240))
    with pytest.raises(ValueError, match="one of"):
        task_index("stack")


def test_null_goal():
    g = null_goal()
    np.testing.assert_array_equal(g, [1, 0, 0, 0, 0, 0, 0, 0])


def test_resize_and_crop_keep_the_goal_vector_consistent():
    p = Prompt("displacement", (160.0, 120.0), (320.0, 30.0), (640, 480))
    r = p.resized((320, 240))
    assert r.u1 == (80.0, 60.0) and r.image_size == (320, 240)
    np.testing.assert_allclose(r.goal_vector(), p.goal_vector())  # normalised coords do not change
    c = p.cropped(10, 20, 600, 440)
    assert c.u1 == (150.0, 100.0) and c.u2 == (310.0, 10.0) and c.image_size == (600, 440)
    s = Prompt("singulation", (100.0, 100.0), (200.0, 100.0), (320, 240))
    np.testing.assert_allclose(s.cropped(5, 5, 300, 200).goal_vector()[6:], [1.0, 0.0])


def test_from_goal_vector_round_trip():
    p = Prompt("grouping", (33.0, 44.0), (200.0, 100.0), (320, 240))
    q = Prompt.from_goal_vector(p.goal_vector(), (320, 240))
    assert q.task == p.task
    np.testing.assert_allclose(q.u1 + q.u2, p.u1 + p.u2, atol=1e-4)
    with pytest.raises(ValueError, match="null"):
        Prompt.from_goal_vector(null_goal(), (320, 240))


@pytest.mark.parametrize("u1", [(-5.0, 10.0), (1e9, 10.0), (10.0, -0.001), (320.001, 10.0), (10.0, 241.0)])
def test_pixels_outside_the_image_are_rejected(u1):
    """Issue 18: negative and huge pixels used to become goal-vector entries in the millions."""
    with pytest.raises(ValueError, match=r"u1=.* outside the 320x240 image.*\[0, 320\] x \[0, 240\]"):
        Prompt("displacement", u1, (20.0, 20.0), (320, 240))
    with pytest.raises(ValueError, match="u2="):
        Prompt("grouping", (20.0, 20.0), u1, (320, 240))


def test_the_closed_image_border_is_inside():
    g = Prompt("displacement", (0.0, 0.0), (320.0, 240.0), (320, 240)).goal_vector()
    np.testing.assert_array_equal(g[4:], [0, 0, 1, 1])


@pytest.mark.parametrize(
    "size", [(320.5, 240), (True, 240), ("320", 240), (320,), 320, None, (0, 240), (2**40, 240)]
)
def test_bad_image_sizes_are_rejected(size):
    with pytest.raises(ValueError, match="image_size"):
        Prompt("grouping", (1.0, 1.0), (2.0, 2.0), size)


@pytest.mark.parametrize("u", [None, "12", (1.0,), (1.0, 2.0, 3.0), (True, 1.0), ("1", "2"), {1.0, 2.0}])
def test_malformed_pixels_are_rejected(u):
    with pytest.raises(ValueError, match="u1 must be"):
        Prompt("grouping", u, (2.0, 2.0), (320, 240))


def test_values_are_normalised_to_plain_tuples():
    p = Prompt("grouping", np.array([1, 2]), [3.5, 4], (np.int64(320), np.int32(240)))
    assert p.u1 == (1.0, 2.0) and p.u2 == (3.5, 4.0) and p.image_size == (320, 240)
    assert all(type(v) is float for v in p.u1 + p.u2) and all(type(v) is int for v in p.image_size)
    hash(p)


def test_a_crop_that_cuts_the_prompt_off_names_the_crop():
    p = Prompt("displacement", (160.0, 120.0), (320.0, 0.0), (640, 480))
    with pytest.raises(ValueError, match=r"crop \[10, 610\) x \[20, 460\) of the 640x480 image.*u2="):
        p.cropped(10, 20, 600, 440)
    with pytest.raises(ValueError, match=r"crop .*u1="):
        p.cropped(200, 0, 100, 100)


def test_a_crop_moves_a_singulation_u2_onto_its_border_keeping_the_direction():
    s = Prompt("singulation", (100.0, 100.0), (300.0, 150.0), (320, 240))
    c = s.cropped(50, 50, 100, 100)  # u2 -> (250, 100): off the 100 x 100 crop
    assert c.u1 == (50.0, 50.0) and c.u2[0] == pytest.approx(100.0)
    np.testing.assert_allclose(c.goal_vector()[6:], s.goal_vector()[6:], atol=1e-7)


@pytest.mark.parametrize("u1", [(300.0, 20.0), (5.0, 235.0), (160.0, 120.0)])
def test_from_goal_vector_keeps_a_singulation_u2_in_the_image(u1):
    """u2 was placed 50 px along the direction, off the image near its border."""
    p = Prompt("singulation", u1, (u1[0] + (3.0 if u1[0] > 160 else -3.0), u1[1] - 4.0), (320, 240))
    q = Prompt.from_goal_vector(p.goal_vector(), (320, 240))
    assert 0 <= q.u2[0] <= 320 and 0 <= q.u2[1] <= 240
    np.testing.assert_allclose(q.goal_vector(), p.goal_vector(), atol=1e-6)
    length = np.hypot(q.u2[0] - q.u1[0], q.u2[1] - q.u1[1])
    assert length == pytest.approx(50.0) if u1 == (160.0, 120.0) else 0 < length < 50.0
