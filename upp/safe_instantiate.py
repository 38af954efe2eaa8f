"""Instantiate a Hydra config read from a file only if it builds nothing but upp's own modules.

``hydra.utils.instantiate`` calls whatever ``_target_`` names, so the model config stored in a
checkpoint (plain data, which loads weights-only) could name ``builtins.open`` or
``pathlib.Path.write_text`` and write any file. A config from a file is therefore checked first:
every ``_target_``, at any depth (nested mappings, lists, ``_args_``), must name a
``torch.nn.Module`` subclass defined in upp (``upp.models.dit.DiT``); upp's model configs use no
third-party target, so none is allowed. The Hydra keys ``_partial_``, ``_recursive_`` and
``_convert_`` must have their documented types. The config is resolved before the check and the
checked copy is what gets instantiated, so an interpolation cannot swap a target in afterwards.

The user's own composed config (``upp-train``, ``upp-collect``) is trusted and instantiated directly.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

from torch import nn

CONVERT_MODES = ("none", "partial", "object", "all")


def safe_instantiate(cfg: Any, source: str, name: str) -> Any:
    """``hydra.utils.instantiate(cfg)`` after :func:`check_targets`; ``cfg`` is a mapping or DictConfig.

    ``source`` says where the config came from (``"checkpoint '/x/a.ckpt'"``) and ``name`` is its
    path inside it (``"model"``); both go into the error.
    """
    from hydra.utils import instantiate
    from omegaconf import DictConfig, OmegaConf

    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
    if not isinstance(plain, Mapping):
        raise ValueError(f"{source}: {name} must be a mapping with a _target_, got {type(plain).__name__}")
    check_targets(plain, source, name)
    return instantiate(plain)


def check_targets(node: Any, source: str, name: str) -> None:
    """Raise ``ValueError`` naming the first entry of ``node`` (at path ``name``) that is not allowed."""
    if isinstance(node, Mapping):
        for key, value in node.items():
            where = f"{name}.{key}"
            if key == "_target_":
                _check_target(value, source, where)
            elif key in ("_partial_", "_recursive_") and not isinstance(value, bool):
                raise ValueError(f"{source}: {where} must be true or false, got {value!r}")
            elif key == "_convert_" and str(value).lower() not in CONVERT_MODES:
                raise ValueError(f"{source}: {where} must be one of {CONVERT_MODES}, got {value!r}")
            else:
                if key == "_args_" and not isinstance(value, list | tuple):
                    raise ValueError(f"{source}: {where} must be a list, got {type(value).__name__}")
                check_targets(value, source, where)
    elif isinstance(node, list | tuple):
        for i, item in enumerate(node):
            check_targets(item, source, f"{name}[{i}]")
    elif isinstance(node, str) and "${" in node:
        # What is left after resolving was escaped (\${...}); instantiate would resolve it again.
        raise ValueError(f"{source}: refusing {name}={node!r} (an interpolation left after resolving)")


def _check_target(target: Any, source: str, where: str) -> None:
    if not (isinstance(target, str) and _is_upp_module_class(target)):
        raise ValueError(
            f"{source}: refusing to instantiate {where}={target!r} "
            "(only upp's own classes are allowed: torch.nn.Module subclasses defined in upp and its "
            "camera calibration, upp.camera.CameraConfig)"
        )


def _config_classes() -> tuple[type, ...]:
    """Frozen plain-data config dataclasses a model config may build (a camera calibration)."""
    from upp.camera import CameraConfig

    return (CameraConfig,)


def _is_upp_module_class(target: str) -> bool:
    """Whether the dotted path ``target`` names a ``torch.nn.Module`` subclass defined in upp."""
    parts = target.split(".")
    if parts[0] != "upp" or not all(p.isidentifier() for p in parts):
        return False
    for i in range(len(parts) - 1, 0, -1):  # the longest importable module prefix, then attributes
        try:
            obj: Any = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr, None)
        module = getattr(obj, "__module__", None) or ""
        if any(obj is cls for cls in _config_classes()):
            return True
        return (
            isinstance(obj, type)
            and issubclass(obj, nn.Module)
            and (module == "upp" or module.startswith("upp."))
        )
    return False
