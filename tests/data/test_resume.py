"""Resuming, appending, refusing duplicates, and what an interrupted write leaves behind."""

from __future__ import annotations

import multiprocessing
import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from tests.data.conftest import HW, LEROBOT_FIXTURE, make_episode, write_dataset
from upp import keys
from upp.data import layout
from upp.data.episode import Episode, push_features
from upp.data.reader import DatasetError, LeRobotReader
from upp.data.video import VideoOptions
from upp.data.writer import LeRobotWriter


def assert_holds(root: Path, episodes: list[Episode]) -> None:
    """``root`` validates and holds exactly ``episodes``, in order."""
    reader = LeRobotReader(root)
    reader.validate(decode=True)
    assert reader.num_episodes == len(episodes)
    assert reader.episode_tasks() == [ep.task for ep in episodes]
    state = reader.read_columns([keys.STATE])[keys.STATE]
    np.testing.assert_array_equal(state, np.concatenate([ep.data[keys.STATE] for ep in episodes]))


def test_resume_appends_and_refuses_duplicates(tmp_path):
    eps = [make_episode(s, 5 + s) for s in range(5)]
    root = write_dataset(tmp_path / "ds", eps[:3])
    with LeRobotWriter(root, push_features(HW, HW)) as writer:
        assert writer.recorded_seeds() == {0, 1, 2}
        assert writer.recorded_seeds(eps[1].task) == {1}
        assert writer.num_episodes == 3
        with pytest.raises(ValueError, match=r"scene seed 1 .* already recorded"):
            writer.add_episode(make_episode(1, 4))
        assert writer.add_episode(eps[3]) == 3
    with LeRobotWriter(root) as writer:  # features may be omitted when resuming
        assert writer.add_episode(eps[4]) == 4
    assert_holds(root, eps)
    reader = LeRobotReader(root)
    assert len(reader.data_files()) == 1  # appended to the same files, timestamps continuing
    np.testing.assert_allclose(
        reader.episodes[f"videos/{keys.IMAGE_TABLE}/from_timestamp"],
        np.cumsum([0] + [ep.length for ep in eps[:-1]]) / keys.FPS,
    )
    assert not (root / layout.STAGING_DIR).exists()


def test_resume_refuses_a_different_dataset_shape(dataset):
    with pytest.raises(ValueError, match="features differ"):
        LeRobotWriter(dataset, push_features((HW[0] * 2, HW[1]), HW))
    with pytest.raises(ValueError, match="recorded at 10 fps, not 15"):
        LeRobotWriter(dataset, fps=15)
    with pytest.raises(ValueError, match="encoded as av1; cannot append h264"):
        LeRobotWriter(dataset, video=VideoOptions(codec="h264"))
    LeRobotWriter(dataset).close()  # and the failed attempts released the lock


def test_one_writer_per_dataset(dataset):
    with LeRobotWriter(dataset), pytest.raises(RuntimeError, match="open in another writer"):
        LeRobotWriter(dataset)


def test_refuses_to_create_inside_a_non_dataset_folder(tmp_path):
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(FileExistsError, match="not empty"):
        LeRobotWriter(tmp_path, push_features(HW, HW))


def test_frame_by_frame_api_matches_whole_episodes(tmp_path):
    ep = make_episode(4, 6)
    with LeRobotWriter(tmp_path / "a", push_features(HW, HW)) as writer:
        for t in range(3):  # an abandoned attempt
            writer.add_frame({k: v[t] for k, v in ep.data.items()})
        writer.discard_episode()
        for t in range(ep.length):
            writer.add_frame({k: v[t] for k, v in ep.data.items()})
        assert writer.save_episode(ep.task, scene_seed=ep.scene_seed) == 0
    assert_holds(tmp_path / "a", [ep])


def test_episode_metadata_columns(tmp_path):
    eps = [make_episode(s, 4) for s in range(2)]
    for i, ep in enumerate(eps):
        ep.metadata = {"num_objects": 2 + i, "final_error_m": 0.01 * i}
    root = write_dataset(tmp_path / "ds", eps)
    table = pq.read_table(root / layout.episodes_path(0, 0))
    assert table.column("upp/num_objects").to_pylist() == [2, 3]
    with LeRobotWriter(root) as writer, pytest.raises(ValueError, match="metadata keys"):
        writer.add_episode(make_episode(7, 4))


def test_appending_to_a_dataset_written_by_lerobot(tmp_path):
    root = Path(shutil.copytree(LEROBOT_FIXTURE, tmp_path / "lerobot"))
    h, w = 48, 64
    n = 5
    data = {
        keys.IMAGE_TABLE: np.full((n, h, w, 3), 90, np.uint8),
        keys.IMAGE_WRIST: np.full((n, h, w, 3), 30, np.uint8),
        keys.STATE: np.ones((n, 7), np.float32),
        keys.ACTION: np.ones((n, 7), np.float32),
        keys.ENV_STATE: np.zeros((n, keys.ENV_STATE_DIM), np.float32),
        keys.PROMPT: np.zeros((n, 4), np.float32),
    }
    with LeRobotWriter(root) as writer:
        assert writer.add_episode(Episode("grouping", data, scene_seed=11)) == 4
    reader = LeRobotReader(root)
    reader.validate(decode=True)
    assert reader.num_episodes == 5 and reader.task_counts()["grouping"] == 2
    # LeRobot loads all episodes files as one table: their schemas must agree.
    schemas = [pq.read_schema(p) for p in sorted((root / layout.EPISODES_DIR).glob("*/*.parquet"))]
    assert len(schemas) == 2 and all(s.equals(schemas[0]) for s in schemas)
    assert [f.mean() for f in reader.episode_frames(keys.IMAGE_TABLE, 4)] == pytest.approx([90] * n, abs=2)


# ---------------------------------------------------------------------- interrupted writes


def _crash_on_replace(root: Path, episodes: list[Episode], crash_at: int) -> None:
    """In a child process: add ``episodes`` and die (no cleanup, like a kill) at the
    ``crash_at``-th ``os.replace``."""
    real_replace, calls = os.replace, [0]

    def replace(src, dst):
        calls[0] += 1
        if calls[0] == crash_at:
            os._exit(17)
        real_replace(src, dst)

    os.replace = replace
    with LeRobotWriter(root, push_features(HW, HW)) as writer:
        for ep in episodes:
            writer.add_episode(ep)
    os._exit(0)


def _run_child(root: Path, episodes: list[Episode], crash_at: int) -> int:
    proc = multiprocessing.get_context("fork").Process(
        target=_crash_on_replace, args=(root, episodes, crash_at)
    )
    proc.start()
    proc.join(60)
    return proc.exitcode


def test_interrupted_write_never_looks_valid_but_wrong(tmp_path):
    """Kill the writer at every rename of a commit: the dataset is either refused or holds exactly
    the episodes committed so far; reopening finishes or drops the interrupted episode."""
    eps = [make_episode(s, 6) for s in range(3)]
    template = write_dataset(tmp_path / "template", eps[:2])
    outcomes = set()
    for crash_at in range(1, 50):
        root = Path(shutil.copytree(template, tmp_path / f"crash{crash_at}"))
        code = _run_child(root, eps[2:], crash_at)
        if code == 0:
            break  # the commit needs fewer renames than crash_at: every point was covered
        assert code == 17
        journal = layout.journal_path(root).exists()
        try:
            reader = LeRobotReader(root)
            reader.validate(decode=True)
            n = reader.num_episodes
        except DatasetError as e:
            assert journal, f"crash at rename {crash_at} broke a dataset without a journal: {e}"
            n = None
        if n is not None:
            assert n in (2, 3)
            assert_holds(root, eps[:n])
        writer = LeRobotWriter(root)
        assert writer.recovered_commit == journal
        writer.close()
        expected = 3 if journal or n == 3 else 2
        assert_holds(root, eps[:expected])
        outcomes.add(("refused" if n is None else f"valid-{n}", expected))
    else:
        pytest.fail("the commit never completed")
    assert ("refused", 3) in outcomes and ("valid-2", 2) in outcomes  # both sides of the journal were hit


def test_interrupted_first_episode_leaves_no_dataset(tmp_path):
    root = tmp_path / "new"
    assert _run_child(root, [make_episode(0, 5)], crash_at=1) == 17
    with pytest.raises(DatasetError, match="missing meta file"):
        LeRobotReader(root)
    with LeRobotWriter(root, push_features(HW, HW)) as writer:  # starts afresh
        assert writer.num_episodes == 0
        writer.add_episode(make_episode(1, 5))
    assert_holds(root, [make_episode(1, 5)])


def test_prompt_image_size_must_match_the_dataset(tmp_path):
    ep = make_episode(0, 4)
    ep.prompt_image_size = (640, 480)
    with pytest.raises(ValueError, match=r"clicked on a 640x480 image .* 64x48"):
        write_dataset(tmp_path / "ds", [ep])


def test_a_refused_open_leaves_the_dataset_clean(dataset):
    with pytest.raises(ValueError, match="features differ"):
        LeRobotWriter(dataset, push_features((HW[0] * 2, HW[1]), HW))
    assert not (dataset / layout.STAGING_DIR).exists()
