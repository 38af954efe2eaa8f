"""Feature statistics: per episode, aggregated, and the uint8 image path."""

from __future__ import annotations

import numpy as np
import pytest

from upp.data import layout, stats


def test_vector_stats_match_numpy():
    x = np.random.default_rng(0).normal(size=(200, 3)).astype(np.float32)
    s = stats.vector_stats(x)
    assert set(s) == set(layout.STAT_NAMES)
    np.testing.assert_allclose(s["mean"], x.mean(0, dtype=np.float64), rtol=1e-6)
    np.testing.assert_allclose(s["std"], x.std(0, dtype=np.float64), rtol=1e-6)
    np.testing.assert_allclose(s["q90"], np.quantile(x.astype(np.float64), 0.9, axis=0))
    assert s["count"].tolist() == [200] and s["min"].shape == (3,)
    with pytest.raises(ValueError, match="non-empty"):
        stats.vector_stats(np.zeros((0, 3)))


def test_aggregate_is_exact_for_moments_and_extremes():
    rng = np.random.default_rng(1)
    parts = [rng.normal(loc=i, size=(n, 4)) for i, n in enumerate((5, 50, 17))]
    agg = stats.aggregate([{"x": stats.vector_stats(p)} for p in parts])["x"]
    whole = stats.vector_stats(np.concatenate(parts))
    for name in ("min", "max", "mean", "std", "count"):
        np.testing.assert_allclose(agg[name], whole[name], rtol=1e-10)
    # quantiles: count-weighted means of the parts' quantiles (LeRobot's convention)
    expected_q50 = sum(len(p) * np.quantile(p, 0.5, axis=0) for p in parts) / 72
    np.testing.assert_allclose(agg["q50"], expected_q50)


def test_image_stats_per_channel_on_unit_range():
    frames = np.zeros((4, 8, 6, 3), np.uint8)
    frames[..., 0] = 255
    frames[:, :4, :, 1] = 51  # half the pixels of channel 1 at 0.2, half at 0
    s = stats.image_stats(frames)
    assert all(v.shape == (3, 1, 1) for k, v in s.items() if k != "count")
    np.testing.assert_allclose(s["mean"].ravel(), [1.0, 0.1, 0.0])
    np.testing.assert_allclose(s["std"].ravel(), [0.0, 0.1, 0.0])
    np.testing.assert_allclose(s["min"].ravel(), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(s["max"].ravel(), [1.0, 0.2, 0.0])
    np.testing.assert_allclose(s["q01"].ravel(), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(s["q99"].ravel(), [1.0, 0.2, 0.0])
    assert s["count"].tolist() == [4]


def test_image_stats_sample_long_episodes_like_lerobot():
    frames = np.zeros((1000, 4, 4, 3), np.uint8)
    assert stats.image_stats(frames)["count"].tolist() == [177]  # LeRobot: int(1000 ** 0.75)


def test_json_round_trip():
    s = {"x": stats.vector_stats(np.arange(10.0))}
    back = stats.from_json(stats.to_json(s))
    for name, v in s["x"].items():
        np.testing.assert_array_equal(back["x"][name], v)
