"""Console entry points: thin ``@hydra.main`` wrappers around plain functions that tests call.

The configs live in the repository's top-level ``conf/``, installed as the package ``upp.conf``
(``pip install .`` or ``pip install -e .``); ``UPP_CONFIG_DIR`` points the entry points at another copy.
"""

from __future__ import annotations

import os
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from upp.structured import register as register_structured_configs


def _config_dir() -> str:
    """``UPP_CONFIG_DIR`` if set, else the installed ``upp.conf`` package (the checkout's ``conf/``
    under an editable install)."""
    if os.environ.get("UPP_CONFIG_DIR"):
        return os.environ["UPP_CONFIG_DIR"]
    from importlib.resources import files

    return str(files("upp.conf"))


CONFIG_DIR = _config_dir()
register_structured_configs()  # the dataclass schemas the YAML files extend (upp.structured)


def path_slug(text: str) -> str:
    """One path component from an override string: ``model/objective=diffusion`` ->
    ``model.objective=diffusion`` (multirun job directories; see ``conf/hydra/default.yaml``)."""
    return str(text).replace("/", ".")


OmegaConf.register_new_resolver("upp_slug", path_slug, replace=True)


def _shipped_listing() -> str:
    """The shipped policies' names, for ``upp-eval --help`` (``${upp_shipped:}`` in conf/eval.yaml)."""
    from upp.weights import shipped_names

    return ", ".join(shipped_names()) or "none"


OmegaConf.register_new_resolver("upp_shipped", _shipped_listing, replace=True)


def _check_config_dir() -> None:
    if not Path(CONFIG_DIR, "train.yaml").is_file():
        raise SystemExit(
            f"upp: no Hydra configs at {CONFIG_DIR!r}; install upp with `pip install .` (its configs "
            "ship as upp.conf) or set UPP_CONFIG_DIR to the project's conf/ folder"
        )


@hydra.main(config_path=CONFIG_DIR, config_name="train", version_base="1.3")
def _train(cfg: DictConfig) -> float | None:
    from upp.train import train

    metrics = train(cfg)
    value = metrics.get(cfg.monitor)
    return None if value is None else float(value)  # for Hydra sweepers


@hydra.main(config_path=CONFIG_DIR, config_name="collect", version_base="1.3")
def _collect(cfg: DictConfig) -> None:
    from upp.collect.collect import collect

    collect(cfg)


@hydra.main(config_path=CONFIG_DIR, config_name="eval", version_base="1.3")
def _eval(cfg: DictConfig) -> None:
    from upp.eval.run import evaluate

    evaluate(cfg)


@hydra.main(config_path=CONFIG_DIR, config_name="export", version_base="1.3")
def _export(cfg: DictConfig) -> None:
    from upp.export import export_from_config

    export_from_config(cfg)


@hydra.main(config_path=CONFIG_DIR, config_name="clean", version_base="1.3")
def _clean(cfg: DictConfig) -> None:
    from upp.clean.run import run_cleaning

    run_cleaning(cfg)


def train_main() -> None:
    _check_config_dir()
    _train()


def collect_main() -> None:
    _check_config_dir()
    _collect()


def eval_main() -> None:
    _check_config_dir()
    _eval()


def export_main() -> None:
    _check_config_dir()
    _export()


@hydra.main(config_path=CONFIG_DIR, config_name="gui", version_base="1.3")
def _gui(cfg: DictConfig) -> None:
    from upp.gui.app import gui

    gui(cfg)


def gui_main() -> None:
    _check_config_dir()
    _gui()


def clean_main() -> None:
    _check_config_dir()
    _clean()
