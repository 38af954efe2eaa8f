"""Compose the real config tree the way ``@hydra.main`` would, for tests."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, open_dict

from tests.conftest import CONF_DIR
from upp.structured import register as register_structured_configs


def compose_config(
    config_name: str, overrides: list[str] | None = None, output_dir: Path | None = None
) -> DictConfig:
    """The composed ``config_name`` with ``overrides``; ``${hydra:...}`` resolves as in a real run,
    and run outputs go to ``output_dir`` when given."""
    register_structured_configs()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name, overrides=list(overrides or []), return_hydra_config=True)
    if output_dir is not None:
        with open_dict(cfg):
            cfg.hydra.runtime.output_dir = str(output_dir)
    HydraConfig.instance().set_config(cfg)
    return cfg
