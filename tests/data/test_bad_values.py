"""Stored values that the metadata rules out are refused naming the file, the column and the rows:
non-finite numbers (with the episode and frame), and rows of another width than info.json declares."""

from __future__ import annotations

import json
import math

import numpy as np
import pyarrow as pa
import pytest

from tests.data.conftest import LEROBOT_FIXTURE, set_stored_value
from upp import keys
from upp.data import layout
from upp.data.cli import main
from upp.data.reader import DatasetError, LeRobotReader

DATA = layout.data_path({}, 0, 0)


def test_nan_in_an_action_row_fails_the_check_naming_file_episode_and_frame(dataset, capsys):
    relpath = set_stored_value(dataset, keys.ACTION, episode=3, frame=2, value=math.nan, component=4)
    assert relpath.as_posix() == DATA
    assert main(["check", str(dataset)]) == 1
    err = capsys.readouterr().err
    assert f"{DATA}: column 'action' holds non-finite values in 1 of 50 rows: episode 3 frame 2" in err
    assert "action[4] = nan" in err


@pytest.mark.parametrize(
    ("key", "value", "shown"),
    [
        (keys.ACTION, math.inf, "action[1] = inf"),
        (keys.STATE, -math.inf, f"{keys.STATE}[1] = -inf"),
        (keys.ENV_STATE, math.nan, f"{keys.ENV_STATE}[1] = nan"),
        ("timestamp", math.nan, "timestamp = nan"),  # a scalar column; NaN slips past the timestamp check
    ],
)
def test_validate_refuses_non_finite_values(dataset, key, value, shown):
    set_stored_value(dataset, key, episode=1, frame=5, value=value, component=1 if key != "timestamp" else 0)
    with pytest.raises(DatasetError) as err:
        LeRobotReader(dataset).validate()
    assert err.value.path == dataset / DATA
    assert f"column {key!r} holds non-finite values in 1 of 50 rows: episode 1 frame 5 ({shown})" in str(
        err.value
    )


def test_many_bad_rows_are_counted_and_the_first_few_named(dataset):
    for frame in range(7):  # all of episode 1
        set_stored_value(dataset, keys.ACTION, episode=1, frame=frame, value=math.nan)
    with pytest.raises(DatasetError) as err:
        LeRobotReader(dataset).validate()
    problem = err.value.problem
    assert "7 of 50 rows: the first 5: episode 1 frame 0 (action[0] = nan)" in problem
    assert "episode 1 frame 4" in problem and "episode 1 frame 5" not in problem


def test_declared_shape_that_disagrees_with_the_stored_rows_is_refused(dataset, capsys):
    info = json.loads((dataset / layout.INFO_PATH).read_text())
    info["features"][keys.ACTION]["shape"] = [6]
    (dataset / layout.INFO_PATH).write_text(json.dumps(info))
    expected = (
        f"{DATA}: column 'action': meta/info.json declares shape [6] (6 values a row) but the stored "
        "rows hold 7 (all 50 rows)"
    )
    with pytest.raises(DatasetError) as err:
        LeRobotReader(dataset).validate()
    assert err.value.path == dataset / DATA and expected in str(err.value)
    assert main(["check", str(dataset)]) == 1
    assert expected in capsys.readouterr().err


def test_value_problems_of_variable_lists_nulls_and_nested_rows():
    """Lists of varying length, null rows and values, nested lists, and non-numeric columns."""
    from upp.data.values import value_problems

    table = pa.table(
        {
            "v": pa.array([[1.0, 2.0], [3.0, None], [0.0, 0.0], [1.0, np.nan]]),
            "m": pa.array([[[1.0, 2.0]], [[1.0, 2.0]], [[3.0, 4.0]], [[5.0, 6.0]]]),
            "s": pa.array(["a", "b", "c", "d"]),
            "i": pa.array([1, 2, 3, 4]),
            "episode_index": pa.array([0, 0, 1, 1]),
            "frame_index": pa.array([0, 1, 0, 1]),
        }
    )
    features = {
        "v": {"dtype": "float32", "shape": [2]},
        "m": {"dtype": "float32", "shape": [1, 2]},
        "s": {"dtype": "string", "shape": [1]},
        "i": {"dtype": "int64", "shape": [1]},
        "observation.images.table": {"dtype": "video", "shape": [48, 64, 3]},
    }
    assert value_problems(table, features) == (
        "column 'v' holds non-finite values in 2 of 4 rows: episode 0 frame 1 (v[1] = null), "
        "episode 1 frame 1 (v[1] = nan); every value must be a finite number"
    )
    ragged = table.set_column(0, "v", pa.array([[1.0, 2.0], [3.0], None, [1.0, 2.0]]))
    assert value_problems(ragged, features) == (
        "column 'v': meta/info.json declares shape [2] (2 values a row) but the stored rows hold 0 or 1 "
        "(2 of 4 rows: episode 0 frame 1, episode 1 frame 0)"
    )
    finite = table.set_column(0, "v", pa.array([[1.0, 2.0]] * 4))
    assert value_problems(finite, features) is None
    assert "stored rows hold 2 (all 4 rows)" in value_problems(
        finite, {**features, "m": {**features["m"], "shape": [3]}}
    )


def test_intact_datasets_pass(dataset):
    LeRobotReader(dataset).validate()
    LeRobotReader(LEROBOT_FIXTURE).validate()
