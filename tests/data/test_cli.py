"""``upp-data check`` and ``upp-data show``."""

from __future__ import annotations

import cv2
import pytest

from tests.data.conftest import LEROBOT_FIXTURE
from upp.data import layout
from upp.data.cli import main
from upp.data.reader import LeRobotReader


def test_check_prints_the_summary(dataset, capsys):
    assert main(["check", str(dataset), "--decode"]) == 0
    out = capsys.readouterr().out
    assert "episodes  6" in out and "frames    50 (5.0 s at 10 fps)" in out
    assert "displacement: 2, grouping: 2, singulation: 2" in out
    assert "observation.images.table         video    [48, 64, 3]  av1 yuv420p" in out
    assert out.strip().endswith("(all frames decoded)")


def test_check_fails_with_the_file_and_the_problem(dataset, capsys):
    (dataset / layout.STATS_PATH).unlink()
    assert main(["check", str(dataset)]) == 1
    err = capsys.readouterr().err
    assert "stats.json: missing meta file" in err


def test_show_writes_a_contact_sheet_and_a_video(dataset, tmp_path):
    png = tmp_path / "ep1.png"
    assert main(["show", str(dataset), "--episode", "1", "--out", str(png)]) == 0
    sheet = cv2.imread(str(png))
    assert (
        sheet is not None and sheet.shape[1] == 3 * 2 * 64 + 2 * 2
    )  # 3 columns of (table | wrist), 2 px gaps
    mp4 = tmp_path / "ep1.mp4"
    assert main(["show", str(LEROBOT_FIXTURE), "--episode", "3", "--out", str(mp4)]) == 0
    assert mp4.stat().st_size > 0


@pytest.mark.parametrize("args", [["--episode", "9"], ["--episode", "0", "--suffix"]])
def test_show_refuses_bad_arguments(dataset, tmp_path, args, capsys):
    if args[-1] == "--suffix":
        args = [*args[:-1], "--out", str(tmp_path / "x.gif")]
        expected = "must end in .mp4 or .png"
    else:
        args = [*args, "--out", str(tmp_path / "x.png")]
        expected = f"episode must be in [0, {LeRobotReader(dataset).num_episodes})"
    assert main(["show", str(dataset), *args]) == 1
    assert expected in capsys.readouterr().err
