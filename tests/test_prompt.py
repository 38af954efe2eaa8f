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
    p = Prompt("displacement", (160.0, 120.0), (320.0, 0.0), (640, 480))
    r = p.resized((320, 240))
    assert r.u1 == (80.0, 60.0) and r.image_size == (320, 240)
    np.testing.assert_allclose(r.goal_vector(), p.goal_vector())  # normalised coords do not change
    c = p.cropped(10, 20, 600, 440)
    assert c.u1 == (150.0, 100.0) and c.image_size == (600, 440)
    s = Prompt("singulation", (100.0, 100.0), (200.0, 100.0), (320, 240))
    np.testing.assert_allclose(s.cropped(5, 5, 300, 200).goal_vector()[6:], [1.0, 0.0])


def test_from_goal_vector_round_trip():
    p = Prompt("grouping", (33.0, 44.0), (200.0, 100.0), (320, 240))
    q = Prompt.from_goal_vector(p.goal_vector(), (320, 240))
    assert q.task == p.task
    np.testing.assert_allclose(q.u1 + q.u2, p.u1 + p.u2, atol=1e-4)
    with pytest.raises(ValueError, match="null"):
        Prompt.from_goal_vector(null_goal(), (320, 240))
