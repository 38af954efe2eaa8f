"""``gui(cfg)``: the prompt page from the composed ``conf/gui.yaml`` (the console entry ``upp-gui``,
``upp.cli.gui_main``, only adds ``@hydra.main``)."""

from __future__ import annotations

import asyncio
import dataclasses
import gc
import webbrowser
from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from upp.gui.episode import RunSettings
from upp.gui.server import serve
from upp.gui.session import SessionConfig


def session_config(cfg: DictConfig) -> SessionConfig:
    """The session's settings from the config; errors name the key."""
    names = {f.name for f in dataclasses.fields(SessionConfig)} - {"run"}
    values: dict[str, Any] = {
        k: OmegaConf.to_object(cfg[k]) if OmegaConf.is_config(cfg[k]) else cfg[k] for k in names
    }
    run = RunSettings.parse(OmegaConf.to_container(cfg.run), RunSettings())
    return SessionConfig(**values, run=run)


def gui(cfg: DictConfig) -> None:
    """Serve the page until Ctrl-C."""
    session = session_config(cfg)
    port = cfg.port
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ValueError(f"port must be an integer in [0, 65535], got {port!r}")
    opener = webbrowser.open if cfg.get("open_browser") else None
    asyncio.run(serve(session, instantiate(cfg.env), instantiate(cfg.guard), str(cfg.host), port, opener))
    # Everything is closed; the interpreter's final garbage collection of the whole heap (torch,
    # MuJoCo, Hydra) took seconds on a busy machine and frees nothing that matters at exit.
    gc.freeze()
