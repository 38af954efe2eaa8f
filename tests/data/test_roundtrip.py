"""Write -> read round trips, the on-disk layout, and reading a dataset written by LeRobot itself."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from tests.data.conftest import HW, LEROBOT_FIXTURE, make_episode, write_dataset
from upp import keys
from upp.data import layout
from upp.data.reader import LeRobotReader
from upp.data.video import VideoOptions, probe_video

MIN_PSNR_DB = (
    32.0  # lossy coding of the smooth test frames gives ~38 dB; neighbouring frames differ by ~20 dB
)


def psnr_db(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-frame PSNR of (T, H, W, 3) uint8 arrays."""
    mse = ((a.astype(np.float64) - b) ** 2).mean(axis=(1, 2, 3))
    return 10 * np.log10(255.0**2 / np.maximum(mse, 1e-12))


def assert_same_frames(decoded: np.ndarray, original: np.ndarray) -> None:
    """Within codec tolerance, and each decoded frame is nearest to its own original (not a neighbour)."""
    assert decoded.shape == original.shape
    assert psnr_db(decoded, original).min() > MIN_PSNR_DB
    err = np.abs(decoded[:, None].astype(np.int16) - original[None]).mean(axis=(2, 3, 4))  # (T, T)
    np.testing.assert_array_equal(err.argmin(axis=1), np.arange(len(original)))


def test_state_action_exact_and_frames_within_codec_tolerance(dataset, episodes):
    reader = LeRobotReader(dataset)
    reader.validate(decode=True)
    cols = reader.read_columns([keys.STATE, keys.ACTION, keys.ENV_STATE, keys.PROMPT, "episode_index"])
    start = 0
    for e, ep in enumerate(episodes):
        rows = slice(start, start + ep.length)
        np.testing.assert_array_equal(cols[keys.STATE][rows], ep.data[keys.STATE])
        np.testing.assert_array_equal(cols[keys.ACTION][rows], ep.data[keys.ACTION])
        np.testing.assert_array_equal(cols[keys.ENV_STATE][rows], ep.data[keys.ENV_STATE])
        np.testing.assert_array_equal(cols[keys.PROMPT][rows], ep.data[keys.PROMPT])
        assert (cols["episode_index"][rows] == e).all()
        for cam in keys.CAMERAS:
            assert_same_frames(np.stack(list(reader.episode_frames(cam, e))), ep.data[cam])
        start += ep.length


def test_layout_follows_lerobot_v3(dataset, episodes):
    info = json.loads((dataset / layout.INFO_PATH).read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["fps"] == keys.FPS
    assert info["total_episodes"] == len(episodes)
    assert info["total_frames"] == sum(ep.length for ep in episodes)
    assert info["total_tasks"] == 3
    assert info["splits"] == {"train": f"0:{len(episodes)}"}
    for col in layout.DEFAULT_FEATURES:
        assert col in info["features"]
    table_info = info["features"][keys.IMAGE_TABLE]["info"]
    assert table_info["video.codec"] == "av1" and table_info["video.pix_fmt"] == "yuv420p"
    assert info["features"][keys.PROMPT]["info"] == {"image_width_px": HW[1], "image_height_px": HW[0]}

    tasks = pd.read_parquet(dataset / layout.TASKS_PATH)
    assert tasks.index.name == "task" and list(tasks["task_index"]) == [0, 1, 2]

    eps = pq.read_table(dataset / layout.episodes_path(0, 0)).to_pandas()
    assert list(eps["length"]) == [ep.length for ep in episodes]
    assert list(eps[layout.SCENE_SEED_COLUMN]) == [ep.scene_seed for ep in episodes]
    for cam in keys.CAMERAS:  # episodes are concatenated in one mp4 per camera
        from_ts = eps[f"videos/{cam}/from_timestamp"].to_numpy()
        to_ts = eps[f"videos/{cam}/to_timestamp"].to_numpy()
        np.testing.assert_allclose(from_ts, np.cumsum([0] + [ep.length for ep in episodes[:-1]]) / keys.FPS)
        np.testing.assert_allclose(to_ts - from_ts, [ep.length / keys.FPS for ep in episodes])
        probe = probe_video(dataset / layout.video_path(info, cam, 0, 0))
        np.testing.assert_allclose(probe.frame_times_s, np.arange(info["total_frames"]) / keys.FPS, atol=1e-9)
    stat_cols = [c for c in eps.columns if c.startswith(f"stats/{keys.STATE}/")]
    assert sorted(c.rsplit("/", 1)[1] for c in stat_cols) == sorted(layout.STAT_NAMES)

    data = pq.read_table(dataset / layout.data_path(info, 0, 0)).to_pandas()
    np.testing.assert_allclose(data["timestamp"], data["frame_index"] / keys.FPS, atol=1e-6)
    assert list(data["index"]) == list(range(info["total_frames"]))


def test_stats_json_matches_the_data(dataset, episodes):
    st = json.loads((dataset / layout.STATS_PATH).read_text())
    state = np.concatenate([ep.data[keys.STATE] for ep in episodes])
    s = st[keys.STATE]
    assert set(s) == set(layout.STAT_NAMES)
    np.testing.assert_allclose(s["min"], state.min(0), rtol=1e-6)
    np.testing.assert_allclose(s["max"], state.max(0), rtol=1e-6)
    np.testing.assert_allclose(s["mean"], state.mean(0, dtype=np.float64), rtol=1e-6)
    np.testing.assert_allclose(s["std"], state.std(0, dtype=np.float64), rtol=1e-5)
    assert s["count"] == [len(state)]
    img = st[keys.IMAGE_TABLE]
    assert np.asarray(img["mean"]).shape == (3, 1, 1) and np.asarray(img["q50"]).shape == (3, 1, 1)
    frames = np.concatenate([ep.data[keys.IMAGE_TABLE] for ep in episodes]) / 255.0
    np.testing.assert_allclose(np.asarray(img["mean"]).ravel(), frames.mean(axis=(0, 1, 2)), atol=1e-6)
    assert np.min(img["min"]) >= 0.0 and np.max(img["max"]) <= 1.0


def test_h264_round_trip(tmp_path):
    """H.264 (with B-frames: decode order differs from presentation order) appends and reads back."""
    eps = [make_episode(s, n) for s, n in [(3, 8), (4, 5), (5, 9)]]
    root = write_dataset(tmp_path / "h264", eps, video=VideoOptions(codec="h264", crf=18))
    reader = LeRobotReader(root)
    reader.validate(decode=True)
    assert reader.features[keys.IMAGE_TABLE]["info"]["video.codec"] == "h264"
    for e, ep in enumerate(eps):
        assert_same_frames(
            np.stack(list(reader.episode_frames(keys.IMAGE_TABLE, e))), ep.data[keys.IMAGE_TABLE]
        )


def test_files_rotate_at_the_size_limits(tmp_path):
    eps = [make_episode(s, 6) for s in range(4)]
    root = write_dataset(tmp_path / "rot", eps, data_files_size_in_mb=1e-4, video_files_size_in_mb=1e-4)
    reader = LeRobotReader(root)
    reader.validate(decode=True)
    assert len(reader.data_files()) == 4
    assert reader.episodes[f"videos/{keys.IMAGE_TABLE}/file_index"].tolist() == [0, 1, 2, 3]
    assert reader.episodes[f"videos/{keys.IMAGE_TABLE}/from_timestamp"].tolist() == [0.0] * 4
    np.testing.assert_array_equal(
        reader.read_columns([keys.STATE])[keys.STATE][6:12], eps[1].data[keys.STATE]
    )


def test_reads_a_dataset_written_by_lerobot():
    """tests/data/fixtures/lerobot_v3_tiny was recorded by LeRobot 0.4.4 (see make_lerobot_fixture.py):
    two sessions, so two data, video and episodes files."""
    reader = LeRobotReader(LEROBOT_FIXTURE)
    reader.validate(decode=True)
    assert reader.num_episodes == 4 and reader.num_frames == 22
    assert reader.episode_tasks() == ["displacement", "grouping", "displacement", "singulation"]
    assert len(reader.data_files()) == 2
    cols = reader.read_columns([keys.STATE, keys.ACTION, "episode_index", "frame_index"])
    e, i = cols["episode_index"], cols["frame_index"]
    np.testing.assert_allclose(cols[keys.STATE], 100 * e[:, None] + i[:, None] + np.arange(7) / 10, rtol=1e-6)
    np.testing.assert_allclose(cols[keys.ACTION], cols[keys.STATE] + 0.5)
    for ep in range(4):
        grey = [f.mean() for f in reader.episode_frames(keys.IMAGE_TABLE, ep)]
        n = int(reader.episodes["length"][ep])
        np.testing.assert_allclose(grey, 20 * np.arange(n) + 5 * ep, atol=2.0)


def test_episode_validation_names_the_feature(tmp_path):
    ep = make_episode(0, 5)
    ep.data[keys.STATE] = ep.data[keys.STATE][:, :6]
    with pytest.raises(ValueError, match=r"observation.state.*\(T, 7\)"):
        write_dataset(tmp_path / "bad", [ep])
    ep = make_episode(0, 5)
    ep.data[keys.ACTION][2, 1] = np.nan
    with pytest.raises(ValueError, match="action: non-finite value at frame 2"):
        write_dataset(tmp_path / "nan", [ep])
