"""The experts' tuned numbers as nested config dataclasses: the Hydra group ``expert`` exposes every
field (nested ones too) for overrides that reach the expert, refuses bad values naming the key,
and a dataset's recorded expert settings round-trip (a resumed collection with the same settings
is accepted, with others refused)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import OmegaConf

from tests.hydra_utils import compose_config
from tests.sim.experts.grouping_scenes import CFG, HALF
from upp.collect.collect import CollectionState, _settings
from upp.sim.experts import make_expert
from upp.sim.experts.config import (
    ApproachConfig,
    ExpertConfig,
    GroupingConfig,
    RepositionConfig,
    SingulationConfig,
)
from upp.sim.experts.state import PlanarState
from upp.sim.spec import TaskSpec


def _expert_cfg(tmp_path: Path, *overrides: str):
    return compose_config("collect", [f"output_dir={tmp_path / 'ds'}", *overrides], output_dir=tmp_path)


def test_the_defaults_are_the_tuned_values():
    g = GroupingConfig()
    assert g.turn_enter_rad == math.radians(30.0) and g.turn_leave_rad == math.radians(10.0)
    assert g.axis_keep_rad == math.radians(70.0)
    assert g.reposition.steps_m == (0.02, 0.035, 0.05, 0.07)
    assert ExpertConfig().grouping == g and ExpertConfig().singulation.neighbour_bend == 0.0


def test_the_expert_group_composes_to_the_dataclass_defaults(tmp_path: Path):
    assert instantiate(_expert_cfg(tmp_path).expert) == ExpertConfig()


def test_nested_overrides_reach_the_expert(tmp_path: Path):
    cfg = _expert_cfg(
        tmp_path,
        "expert.grouping.turn_enter_rad=0.5",
        "expert.grouping.approach.gap_m=0.006",
        "expert.grouping.reposition.steps_m=[0.02,0.04]",
        "expert.edge_guard.shove_m=0.02",
        "expert.max_speed_m_s=0.08",
    )
    config = instantiate(cfg.expert)
    assert isinstance(config.grouping.approach, ApproachConfig)
    assert config.grouping.reposition.steps_m == (0.02, 0.04)  # (Hydra's list back as a tuple)
    hash(config)  # frozen all the way down
    state = PlanarState(
        np.array([[0.30, 0.0, 0.0], [0.30, 0.15, 0.0]]), np.tile(HALF, (2, 1)), [0.17, 0.0], 0.0
    )
    expert = make_expert("grouping", CFG, config, np.random.default_rng(0))
    expert.reset(state, TaskSpec("grouping", 1, target_index=0))
    assert expert.cfg.grouping.turn_enter_rad == 0.5 and expert.cfg.edge_guard.shove_m == 0.02
    assert expert.ways.cfg.gap_m == 0.006  # the ways in were handed their config
    assert expert.limits.max_speed_m_s == 0.08
    goal, _ = expert.ways.slot(state, expert.approach)
    assert abs(abs(float(goal[1])) - (2 * HALF[1] + 0.006)) < 1e-12  # the slot 6 mm beside the target


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "expert.grouping.turn_enter_rad=-0.5",
            "expert.grouping.turn_enter_rad must be a finite number > 0, got -0.5",
        ),
        (
            "expert.grouping.approach.gap_m=0",
            "expert.grouping.approach.gap_m must be a finite number > 0, got 0.0",
        ),
        (
            "expert.grouping.reposition.push_ticks=0",
            "expert.grouping.reposition.push_ticks must be an integer >= 1, got 0",
        ),
        (
            "expert.grouping.near_side_probability=1.5",
            "expert.grouping.near_side_probability must be a finite number >= 0 and <= 1, got 1.5",
        ),
        (
            "expert.grouping.turn_leave_rad=0.6",
            "expert.grouping.turn_leave_rad must not exceed turn_enter_rad",
        ),
        (
            "expert.singulation.neighbour_bend=-0.1",
            "expert.singulation.neighbour_bend must be a finite number >= 0.0, got -0.1",
        ),
        (
            "expert.contact.touch_weight=2.0",
            "expert.contact.touch_weight must be a finite number > 0 and <= 1, got 2.0",
        ),
        ("expert.max_speed_m_s=0", "expert.max_speed_m_s must be a finite number > 0, got 0.0"),
        ("expert.lever_deadband=1.5", "expert.lever_deadband must be a finite number > 0 and <= 1, got 1.5"),
    ],
)
def test_a_bad_value_is_refused_naming_its_key(override: str, message: str, tmp_path: Path):
    cfg = _expert_cfg(tmp_path, override)
    with pytest.raises(InstantiationException) as info:
        instantiate(cfg.expert)
    assert isinstance(info.value.__cause__, ValueError)
    assert str(info.value.__cause__).startswith(message)


def test_fields_that_may_be_zero_accept_it():
    assert SingulationConfig(neighbour_bend=0.0).neighbour_bend == 0.0
    assert RepositionConfig(max_pushes=0, max_detours=0).max_pushes == 0
    assert GroupingConfig(slot_shift_m=0.0, turn_flips_max=0).slot_shift_m == 0.0
    with pytest.raises(ValueError, match=r"expert\.grouping\.reposition\.steps_m must hold"):
        RepositionConfig(steps_m=())
    with pytest.raises(TypeError, match=r"expert\.grouping\.approach must be of type ApproachConfig"):
        GroupingConfig(approach={"gap_m": 0.004})  # type: ignore[arg-type]


def test_a_wrongly_typed_nested_value_is_hydras_error_naming_the_key(tmp_path: Path):
    with pytest.raises(Exception, match=r"expert\.grouping\.turn_enter_rad=abc"):
        _expert_cfg(tmp_path, "expert.grouping.turn_enter_rad=abc")


def test_recorded_expert_settings_round_trip_through_the_dataset_state(tmp_path: Path):
    root = tmp_path / "ds"
    settings = _settings(_expert_cfg(tmp_path))
    recorded = json.loads(json.dumps(settings))  # as meta/upp_collection.json stores them
    assert recorded["expert"]["grouping"]["turn_enter_rad"] == math.radians(30.0)
    assert instantiate(OmegaConf.create(recorded["expert"])) == ExpertConfig()
    state = CollectionState(settings=recorded)
    state.adopt(_settings(_expert_cfg(tmp_path)), root)  # the same settings: resumed
    state = CollectionState(settings=recorded)
    with pytest.raises(ValueError, match=r"other \['expert'\] settings"):
        state.adopt(_settings(_expert_cfg(tmp_path, "expert.grouping.approach.gap_m=0.006")), root)
