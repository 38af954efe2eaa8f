"""Shared pieces of the table-cleaning tests: hand-made scenes and one cleaning env per module."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from upp.clean.env import CleanEnv
from upp.sim.spec import ObjectSpec, SceneSpec, TaskSpec


def make_scene(poses: list[tuple[float, float, float]]) -> SceneSpec:
    """Blocks of 0.1 kg, friction 0.5 at ``poses`` (x, y, theta); the gripper starts at (0.17, 0)."""
    objs = tuple(ObjectSpec(*p, mass_kg=0.1, friction=0.5) for p in poses)
    return SceneSpec(objs, TaskSpec("grouping", 0, target_index=1), (0.17, 0.0), 0.0)


@pytest.fixture(scope="module")
def env() -> Iterator[CleanEnv]:
    e = CleanEnv()
    yield e
    e.close()
