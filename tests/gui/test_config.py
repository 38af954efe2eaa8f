"""conf/gui.yaml composes into the session's settings; bad values are named before anything starts."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.hydra_utils import compose_config
from upp.gui.app import session_config
from upp.gui.episode import RunSettings


def test_the_default_page_is_the_best_shipped_policy_on_a_grouping_scene(tmp_path: Path):
    cfg = compose_config("gui", output_dir=tmp_path)
    s = session_config(cfg)
    assert (s.policy, s.preset, s.seed, s.task, s.display_height_px) == (
        "cpu_x5_ft",
        "table1/grouping",
        0,
        "grouping",
        480,
    )
    assert s.run == RunSettings() and s.output_dir == str(tmp_path)
    assert (cfg.host, cfg.port, cfg.open_browser) == ("127.0.0.1", 8765, False)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("preset=table9/grouping", "preset must be one of .*got 'table9/grouping'"),
        ("task=pushing", r"task must be one of \['displacement', 'grouping', 'singulation'\], got 'pushing'"),
        ("run.speed=-2", r"speed must be a finite number >= 0.0, got -2"),
        ("run.t_exec=0", r"T_exec must be an integer >= 1, got 0"),
        ("seed=-1", r"seed must be an integer >= 0, got -1"),
    ],
)
def test_bad_settings_are_named(tmp_path: Path, override: str, message: str):
    with pytest.raises(ValueError, match=message):
        session_config(compose_config("gui", [override], output_dir=tmp_path))
