"""Interoperability with LeRobot itself (skipped unless ``lerobot`` is importable).

Run in an environment with LeRobot installed, e.g. ``python -m pytest tests/data/test_lerobot_compat.py``.
Checked here with lerobot 0.4.4 (torchcodec video backend). Without LeRobot the same directions are
covered by the committed fixture ``fixtures/lerobot_v3_tiny`` (recorded by LeRobot's writer).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # never reach for the hub
lerobot_dataset = pytest.importorskip("lerobot.datasets.lerobot_dataset")

from tests.data.conftest import make_episode  # noqa: E402
from tests.data.fixtures.make_lerobot_fixture import EPISODES, FEATURES, record  # noqa: E402
from upp import keys  # noqa: E402
from upp.data.reader import LeRobotReader  # noqa: E402


def test_lerobot_loads_a_dataset_written_by_upp(dataset, episodes):
    ds = lerobot_dataset.LeRobotDataset(
        "upp/test",
        root=dataset,
        delta_timestamps={keys.ACTION: [0.0, 0.1, 0.2], keys.IMAGE_TABLE: [-0.1, 0.0]},
    )
    assert ds.num_episodes == len(episodes) and len(ds) == sum(ep.length for ep in episodes)
    i = 0
    for e, ep in enumerate(episodes):
        for t in range(ep.length):
            item = ds[i]
            assert item["task"] == ep.task and int(item["episode_index"]) == e
            np.testing.assert_array_equal(item[keys.STATE].numpy(), ep.data[keys.STATE][t])
            act_t = np.minimum(np.arange(t, t + 3), ep.length - 1)
            np.testing.assert_array_equal(item[keys.ACTION].numpy(), ep.data[keys.ACTION][act_t])
            np.testing.assert_array_equal(item["action_is_pad"].numpy(), np.arange(t, t + 3) >= ep.length)
            frame = (item[keys.IMAGE_TABLE][-1].permute(1, 2, 0).numpy() * 255).round()
            assert np.abs(frame - ep.data[keys.IMAGE_TABLE][t]).mean() < 3.0
            i += 1


def test_upp_reads_a_dataset_written_by_lerobot(tmp_path):
    root = tmp_path / "lerobot"
    ds = lerobot_dataset.LeRobotDataset.create(
        "upp/fresh", fps=10, features=FEATURES, root=root, use_videos=True
    )
    for e in range(len(EPISODES)):
        record(ds, e)
    ds.finalize()
    reader = LeRobotReader(root)
    reader.validate(decode=True)
    assert reader.episode_tasks() == [t for t, _ in EPISODES]
    state = reader.read_columns([keys.STATE])[keys.STATE]
    assert state.shape == (sum(n for _, n in EPISODES), 7)
    grey = [f.mean() for f in reader.episode_frames(keys.IMAGE_TABLE, 2)]
    np.testing.assert_allclose(grey, 20 * np.arange(EPISODES[2][1]) + 10, atol=2.0)


def test_lerobot_loads_a_resumed_upp_dataset(tmp_path):
    """After an append (a second writer session), LeRobot still reads every frame."""
    from tests.data.conftest import write_dataset
    from upp.data.writer import LeRobotWriter

    root = write_dataset(tmp_path / "ds", [make_episode(0, 5)])
    with LeRobotWriter(root) as writer:
        writer.add_episode(make_episode(1, 6))
    ds = lerobot_dataset.LeRobotDataset("upp/resumed", root=root)
    np.testing.assert_array_equal(ds[7][keys.STATE].numpy(), make_episode(1, 6).data[keys.STATE][2])


def test_lerobot_loads_an_annotated_dataset(tmp_path):
    """``upp-data annotate``'s output (prompts added to a recording without them) opens in LeRobot."""
    from tests.data import foreign
    from upp.data.annotate import annotate
    from upp.prompt import Prompt

    src = foreign.drop_feature(foreign.copy_fixture(tmp_path / "src"), keys.PROMPT)
    prompts = {e: Prompt("grouping", (10.0 + e, 20.0), (30.0, 40.0), (64, 48)) for e in range(4)}
    dst = annotate(src, tmp_path / "annotated", prompts)
    ds = lerobot_dataset.LeRobotDataset("upp/annotated", root=dst)
    assert ds.num_episodes == 4 and len(ds) == LeRobotReader(src).num_frames
    last = ds[len(ds) - 1]
    assert last["task"] == "grouping"
    np.testing.assert_array_equal(last[keys.PROMPT].numpy(), [13.0, 20.0, 30.0, 40.0])


def test_lerobot_loads_the_foreign_fixtures(tmp_path):
    """The rewritten fixtures of ``tests/data/foreign.py`` are LeRobot's layout: LeRobot opens them
    (images stored in the parquet decoded by LeRobot itself; renamed and extra cameras listed)."""
    from tests.data import foreign

    img = foreign.images_in_parquet(foreign.copy_fixture(tmp_path / "img"))
    item = lerobot_dataset.LeRobotDataset("upp/img", root=img)[7]  # episode 1, frame 1: grey 25
    assert item[keys.IMAGE_TABLE].shape == (3, 48, 64)
    assert abs(float(item[keys.IMAGE_TABLE].mean()) * 255 - 25) < 3
    omy = foreign.rename_features(
        foreign.copy_fixture(tmp_path / "omy"), {keys.IMAGE_TABLE: "observation.images.cam_scene1"}
    )
    foreign.copy_camera(omy, "observation.images.cam_scene1", "observation.images.cam_scene2")
    foreign.set_tasks(omy, ["push a", "group b", "push c", "separate d"])
    ds = lerobot_dataset.LeRobotDataset("upp/omy", root=omy)
    assert "observation.images.cam_scene2" in ds.meta.video_keys
    assert ds.meta.tasks.index[int(ds.hf_dataset[0]["task_index"])] == "push a"
