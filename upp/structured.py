"""Config dataclasses as Hydra structured configs: one source of truth for fields and defaults.

:func:`schema` mirrors a frozen config dataclass (``upp.sim.config.EnvConfig``, its nested camera,
gripper, threshold ... configs, ``upp.runtime.guard.GuardConfig``) as a dataclass Hydra can store:
the same fields, types and defaults, plus the ``_target_`` that builds the real class.
:func:`register` stores them in Hydra's ConfigStore (groups ``env``, ``guard`` and ``expert``, each as
``schema``), so the YAML files of those groups list only what differs from the defaults, every
key exists for command-line overrides, and a wrongly typed value (``env.time_limit_s=abc``) is
Hydra's own typed error naming the key. The entry points and the tests' composer call
:func:`register` before composing.
"""

from __future__ import annotations

import copy
import dataclasses
import typing
from collections.abc import Mapping
from functools import cache
from typing import Any

from hydra.core.config_store import ConfigStore


def _field_type(hint: Any) -> Any:
    """The annotation OmegaConf understands for ``hint`` (abstract mappings become ``dict``)."""
    origin = typing.get_origin(hint)
    if origin is Mapping or hint is Mapping:
        args = typing.get_args(hint) or (str, Any)
        return dict[args[0], args[1]]
    return hint


def schema(cls: type, instance: Any = None) -> type:
    """A Hydra-storable dataclass mirroring ``cls`` with the defaults of ``instance`` (default
    ``cls()``): nested config dataclasses become nested schemas, ``_target_`` builds ``cls``."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"schema needs a dataclass, got {cls!r}")
    base = cls() if instance is None else instance
    hints = typing.get_type_hints(cls)
    fields: list[tuple[str, Any, Any]] = [
        ("_target_", str, dataclasses.field(default=f"{cls.__module__}.{cls.__qualname__}"))
    ]
    for f in dataclasses.fields(cls):
        value = getattr(base, f.name)
        if dataclasses.is_dataclass(value):
            sub = schema(type(value), value)
            fields.append((f.name, sub, dataclasses.field(default_factory=sub)))
        elif isinstance(value, Mapping | list):
            default = dict(value) if isinstance(value, Mapping) else list(value)
            fields.append(
                (
                    f.name,
                    _field_type(hints[f.name]),
                    dataclasses.field(default_factory=lambda d=default: copy.copy(d)),
                )
            )
        else:
            fields.append((f.name, _field_type(hints[f.name]), dataclasses.field(default=value)))
    return dataclasses.make_dataclass(f"{cls.__name__}Schema", fields)


@cache
def register() -> None:
    """Store the schemas in Hydra's ConfigStore (idempotent)."""
    from upp.arm.config import ArmEnvConfig
    from upp.runtime.guard import GuardConfig
    from upp.sim.config import EnvConfig
    from upp.sim.experts.config import ExpertConfig

    store = ConfigStore.instance()
    store.store(group="env", name="schema", node=schema(EnvConfig))
    store.store(group="env", name="arm_schema", node=schema(ArmEnvConfig))
    store.store(group="guard", name="schema", node=schema(GuardConfig))
    store.store(group="expert", name="schema", node=schema(ExpertConfig))
