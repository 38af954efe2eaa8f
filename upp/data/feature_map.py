"""Which columns of a LeRobot dataset feed which of upp's inputs: the dataset *feature map*.

upp's batches use fixed keys (``upp.keys``: the table and wrist cameras, the 7-D EE state and
action, the object poses, the prompt). A dataset recorded elsewhere names them its own way (the
authors' OM-Y recordings: ``observation.images.cam_wrist``, ``cam_scene1``, ``cam_scene2``) and
describes its task in free text. A :class:`FeatureMap` says, per upp input, which dataset key
holds it, and how task strings map to upp's skills. Presets: ``conf/data/features/*.yaml``
(``data/features=upp`` for upp's own layout, ``data/features=omy`` for the OM-Y layout).

Task strings: an exact skill name (``displacement``, ``grouping``, ``singulation``) maps to itself;
``tasks`` adds ``{regex: skill}`` rules, matched against the whole string (``re.fullmatch``,
case-insensitive), first match wins.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from upp import keys
from upp.prompt import TASKS

ROLES: tuple[str, ...] = ("table", "wrist")
"""Camera roles upp's models read, in ``keys.CAMERAS`` order."""
ROLE_KEYS: dict[str, str] = dict(zip(ROLES, keys.CAMERAS, strict=True))


@dataclass(frozen=True)
class FeatureMap:
    """Dataset keys of upp's inputs.

    Args:
        cameras: role (``table`` / ``wrist``) -> dataset camera key (null: the dataset has none).
            The prompt's pixels and the goal image refer to the ``table`` camera. A camera of the dataset not named here is
            *ignored*, and reported as such (``upp-data check``, the training log).
        state, action: dataset keys of the EE pose observation and action (7-D, upp's convention).
        env_state: dataset key of the object poses (``keys.ENV_STATE_DIM`` wide), or None.
        prompt: dataset key of the prompt pixels ``[u1x, u1y, u2x, u2y]``, or None (a dataset
            without prompts trains ``model/conditioning=goal_image`` or ``none``).
        tasks: ``{regex: skill}`` rules for task strings that are not skill names.
        resample: a dataset whose fps differs from the control rate (10 Hz) is resampled to it
            (True) or refused (False).
    """

    cameras: Mapping[str, str] = field(default_factory=lambda: dict(ROLE_KEYS))
    state: str = keys.STATE
    action: str = keys.ACTION
    env_state: str | None = keys.ENV_STATE
    prompt: str | None = keys.PROMPT
    tasks: Mapping[str, str] = field(default_factory=dict)
    resample: bool = True

    def __post_init__(self) -> None:
        cameras = {r: k for r, k in dict(self.cameras or {}).items() if k is not None}  # null: no such camera
        unknown = sorted(set(cameras) - set(ROLES))
        if unknown:
            raise ValueError(f"data.features.cameras: roles must be among {list(ROLES)}, got {unknown}")
        if "table" not in cameras:
            raise ValueError(
                "data.features.cameras needs a 'table' camera (the prompt and goal image refer to it), "
                f"got {cameras}"
            )
        dup = sorted({k for k in cameras.values() if list(cameras.values()).count(k) > 1})
        if dup:
            raise ValueError(f"data.features.cameras maps two roles to the same dataset key {dup}")
        for pattern, skill in dict(self.tasks or {}).items():
            if skill not in TASKS:
                raise ValueError(
                    f"data.features.tasks[{pattern!r}] must be one of {list(TASKS)}, got {skill!r}"
                )
            try:
                re.compile(pattern)
            except re.error as e:
                raise ValueError(f"data.features.tasks: {pattern!r} is not a regular expression ({e})") from e
        object.__setattr__(self, "cameras", cameras)
        object.__setattr__(self, "tasks", dict(self.tasks or {}))

    # ------------------------------------------------------------------ keys

    def camera(self, role: str) -> str | None:
        """The dataset key of camera ``role`` (None: not mapped)."""
        return self.cameras.get(role)

    def source_keys(self) -> dict[str, str]:
        """upp key -> dataset key of every mapped input."""
        out = {ROLE_KEYS[role]: key for role, key in self.cameras.items()}
        out[keys.STATE], out[keys.ACTION] = self.state, self.action
        if self.env_state is not None:
            out[keys.ENV_STATE] = self.env_state
        if self.prompt is not None:
            out[keys.PROMPT] = self.prompt
        return out

    def ignored_cameras(self, camera_keys: Sequence[str]) -> list[str]:
        """The dataset's cameras (``camera_keys``) that no role reads."""
        used = set(self.cameras.values())
        return [k for k in camera_keys if k not in used]

    # ------------------------------------------------------------------ tasks

    def skill(self, task: str) -> str | None:
        """The skill a task string maps to (None: no rule matches)."""
        if task in TASKS:
            return task
        for pattern, skill in self.tasks.items():
            if re.fullmatch(pattern, task, flags=re.IGNORECASE):
                return skill
        return None

    def describe(self) -> str:
        """One line: the mapped keys, for logs and ``upp-data check``."""
        pairs = ", ".join(f"{k} <- {v}" for k, v in self.source_keys().items() if k != v)
        return pairs or "upp's own keys"


def as_feature_map(value: FeatureMap | Mapping | None) -> FeatureMap:
    """A :class:`FeatureMap` from itself, a config mapping (``data.features``) or None (upp's layout)."""
    if value is None:
        return FeatureMap()
    if isinstance(value, FeatureMap):
        return value
    if isinstance(value, Mapping):
        fields = {k: v for k, v in dict(value).items() if k != "_target_"}
        unknown = sorted(set(fields) - set(FeatureMap.__dataclass_fields__))
        if unknown:
            raise ValueError(
                f"data.features has unknown keys {unknown}; expected {sorted(FeatureMap.__dataclass_fields__)}"
            )
        return FeatureMap(**fields)
    raise TypeError(f"data.features must be a mapping or a FeatureMap, got {type(value).__name__}")
