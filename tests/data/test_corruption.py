"""Every kind of damaged dataset is refused with an error naming the file and the problem."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from upp import keys
from upp.data import layout
from upp.data.reader import DatasetError, LeRobotReader

DATA = layout.data_path({}, 0, 0)
EPISODES = layout.episodes_path(0, 0)
VIDEO = layout.video_path({}, keys.IMAGE_TABLE, 0, 0)


def open_and_validate(root: Path) -> None:
    LeRobotReader(root).validate()


def truncate(path: Path, keep: float = 0.6) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def rewrite_parquet(path: Path, column: str, values) -> None:
    table = pq.read_table(path)
    i = table.column_names.index(column)
    table = table.set_column(i, column, pa.array(values, type=table.schema.field(column).type))
    pq.write_table(table, path)


def test_intact_dataset_validates(dataset):
    open_and_validate(dataset)


@pytest.mark.parametrize("relpath", [DATA, EPISODES, layout.TASKS_PATH])
def test_truncated_parquet(dataset, relpath):
    truncate(dataset / relpath)
    with pytest.raises(DatasetError, match="truncated or corrupt parquet") as err:
        open_and_validate(dataset)
    assert err.value.path == dataset / relpath


def test_truncated_mp4(dataset):
    truncate(dataset / VIDEO)
    with pytest.raises(DatasetError) as err:
        open_and_validate(dataset)
    assert err.value.path == dataset / VIDEO
    assert "truncated" in err.value.problem


def test_mp4_cut_at_the_end_loses_frames(dataset):
    """A file that still opens but lacks the last frames (moov kept, mdat cut) is caught too."""
    path = dataset / VIDEO
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 200])
    with pytest.raises(DatasetError, match="truncated") as err:
        LeRobotReader(dataset).validate(decode=True)
    assert err.value.path == path


@pytest.mark.parametrize(
    "relpath", [layout.INFO_PATH, layout.TASKS_PATH, EPISODES, layout.STATS_PATH, DATA, VIDEO]
)
def test_missing_file(dataset, relpath):
    (dataset / relpath).unlink()
    with pytest.raises(DatasetError, match="missing") as err:
        open_and_validate(dataset)
    assert relpath.split("/")[0] in str(err.value.path)


def test_missing_episodes_folder(dataset):
    shutil.rmtree(dataset / layout.EPISODES_DIR)
    with pytest.raises(DatasetError, match="no episodes parquet"):
        LeRobotReader(dataset)


def test_episode_length_disagrees_with_the_data(dataset):
    eps = pq.read_table(dataset / EPISODES)
    lengths = eps.column("length").to_numpy().copy()
    lengths[1] += 1
    rewrite_parquet(dataset / EPISODES, "length", lengths)
    with pytest.raises(DatasetError, match=r"mismatched frame counts|do not tile"):
        open_and_validate(dataset)


def test_data_rows_disagree_with_the_episodes(dataset):
    table = pq.read_table(dataset / DATA)
    pq.write_table(table.slice(0, table.num_rows - 2), dataset / DATA)
    with pytest.raises(DatasetError, match="mismatched frame counts") as err:
        open_and_validate(dataset)
    assert err.value.path == dataset / DATA


def test_total_frames_disagrees(dataset):
    info = json.loads((dataset / layout.INFO_PATH).read_text())
    info["total_frames"] += 3
    (dataset / layout.INFO_PATH).write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="total_frames"):
        LeRobotReader(dataset)


def test_video_span_disagrees_with_the_length(dataset):
    eps = pq.read_table(dataset / EPISODES)
    col = f"videos/{keys.IMAGE_WRIST}/to_timestamp"
    to_ts = eps.column(col).to_numpy().copy()
    to_ts[2] += 0.3
    rewrite_parquet(dataset / EPISODES, col, to_ts)
    with pytest.raises(DatasetError, match="mismatched frame counts"):
        LeRobotReader(dataset)


def test_video_offsets_pointing_past_the_file(dataset):
    eps = pq.read_table(dataset / EPISODES)
    for end in ("from_timestamp", "to_timestamp"):
        col = f"videos/{keys.IMAGE_TABLE}/{end}"
        rewrite_parquet(dataset / EPISODES, col, eps.column(col).to_numpy() + 1.0)
    with pytest.raises(DatasetError, match=r"no frame at .* \(truncated\?\)") as err:
        open_and_validate(dataset)
    assert err.value.path == dataset / VIDEO


def test_bad_timestamps(dataset):
    ts = pq.read_table(dataset / DATA).column("timestamp").to_numpy().copy()
    ts[5] += 0.01
    rewrite_parquet(dataset / DATA, "timestamp", ts)
    with pytest.raises(DatasetError, match="bad timestamps: frame 5") as err:
        open_and_validate(dataset)
    assert err.value.path == dataset / DATA


def test_video_timestamps_off_the_frame_grid(tmp_path):
    """An mp4 whose frames are not at i / fps (here: recorded at 12 fps) is refused."""
    from tests.data.conftest import make_episode, write_dataset
    from upp.data.video import VideoOptions, encode_video

    root = write_dataset(tmp_path / "ds", [make_episode(0, 10)])
    encode_video(make_episode(0, 10).data[keys.IMAGE_TABLE], root / VIDEO, 12, VideoOptions())
    with pytest.raises(DatasetError, match="mismatched timestamps"):
        open_and_validate(root)


def test_older_format_is_refused_with_a_pointer_to_the_converter(dataset):
    info = json.loads((dataset / layout.INFO_PATH).read_text())
    info["codebase_version"] = "v2.1"
    (dataset / layout.INFO_PATH).write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="converter"):
        LeRobotReader(dataset)


def test_episode_indices_must_be_contiguous(dataset):
    idx = pq.read_table(dataset / EPISODES).column("episode_index").to_numpy().copy()
    idx[-1] += 5
    rewrite_parquet(dataset / EPISODES, "episode_index", idx)
    with pytest.raises(DatasetError, match="episode_index is not"):
        LeRobotReader(dataset)
