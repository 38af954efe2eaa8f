"""``upp-data annotate``: prompts for recorded episodes, written into a new dataset that upp trains on."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from tests.data import foreign
from tests.data.test_foreign_datasets import check_for, trains
from upp import keys
from upp.data.reader import LeRobotReader
from upp.data_cli import main as data_main

PROMPTS = {  # episode -> (task, u1, u2), pixels of the 64 x 48 table image
    0: ("grouping", (10.0, 20.0), (30.0, 40.0)),
    1: ("singulation", (12.5, 8.0), (50.0, 8.0)),
    2: ("displacement", (60.0, 44.0), (5.0, 5.0)),
    3: ("grouping", (32.0, 24.0), (40.0, 30.0)),
}


@pytest.fixture
def unprompted(tmp_path):
    """The LeRobot-written fixture without its prompt column (a teleoperated recording)."""
    return foreign.drop_feature(foreign.copy_fixture(tmp_path / "recorded"), keys.PROMPT)


def test_annotation_writes_a_new_dataset_that_upp_trains_on(unprompted, tmp_path, capsys):
    before = LeRobotReader(unprompted).fingerprint()
    frames = tmp_path / "frames"
    assert data_main(["annotate", str(unprompted), "--frames", str(frames)]) == 0
    first = cv2.cvtColor(cv2.imread(str(frames / "episode_002.png")), cv2.COLOR_BGR2RGB)
    assert first.shape == (48, 64, 3) and abs(first.mean() - 10) < 3  # frame 0 of episode 2: grey 5 * 2
    template = json.loads((frames / "episode_002.json").read_text())
    assert template == {"task": "displacement", "u1": [None, None], "u2": [None, None]}
    for e in (2, 3):  # two from JSON files, two on the command line
        task, u1, u2 = PROMPTS[e]
        (frames / f"episode_{e:03d}.json").write_text(json.dumps({"task": task, "u1": u1, "u2": u2}))
    argv = ["annotate", str(unprompted), "--out", str(tmp_path / "annotated"), "--prompts", str(frames)]
    for e in (0, 1):
        task, u1, u2 = PROMPTS[e]
        argv += ["--prompt", str(e), task, *map(str, (*u1, *u2))]
    capsys.readouterr()
    assert data_main(argv) == 0, capsys.readouterr().err

    out = LeRobotReader(tmp_path / "annotated")
    out.validate(decode=True)
    assert out.episode_tasks() == [PROMPTS[e][0] for e in range(4)]
    assert out.features[keys.PROMPT]["info"] == {"image_width_px": 64, "image_height_px": 48}
    prompt = out.read_columns([keys.PROMPT])[keys.PROMPT]
    ep_of_row = np.repeat(np.arange(4), out.episodes["length"].to_numpy())
    np.testing.assert_array_equal(prompt, [[*PROMPTS[e][1], *PROMPTS[e][2]] for e in ep_of_row])
    assert set(out.stats) >= {keys.PROMPT, keys.STATE} and out.stats[keys.PROMPT]["min"].shape == (4,)
    assert (
        LeRobotReader(unprompted).fingerprint() == before
        and keys.PROMPT not in LeRobotReader(unprompted).features
    )
    status, report = check_for(tmp_path / "annotated", capsys=capsys)
    assert status == 0, report
    trains(tmp_path, tmp_path / "annotated")


def test_annotation_refuses_missing_episodes_bad_prompts_and_an_existing_output(unprompted, tmp_path, capsys):
    out = str(tmp_path / "annotated")
    assert (
        data_main(
            ["annotate", str(unprompted), "--out", out, "--prompt", "0", "grouping", "1", "2", "3", "4"]
        )
        == 1
    )
    assert "every episode needs a prompt; episodes [1, 2, 3] have none" in capsys.readouterr().err
    assert (
        data_main(["annotate", str(unprompted), "--out", out, "--prompt", "0", "pushing", "1", "2", "3", "4"])
        == 1
    )
    assert (
        "task must be one of ['displacement', 'grouping', 'singulation'], got 'pushing'"
        in capsys.readouterr().err
    )
    assert (
        data_main(
            ["annotate", str(unprompted), "--out", out, "--prompt", "0", "grouping", "99", "2", "3", "4"]
        )
        == 1
    )
    assert "bad prompt" in capsys.readouterr().err
    every = [
        a for e, (task, u1, u2) in PROMPTS.items() for a in ("--prompt", str(e), task, *map(str, (*u1, *u2)))
    ]
    assert data_main(["annotate", str(unprompted), "--out", str(unprompted), *every]) == 1
    assert "exists; annotation writes a new dataset" in capsys.readouterr().err
    assert not (tmp_path / "annotated").exists() and not list(tmp_path.glob(".annotated*"))
