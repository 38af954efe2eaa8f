"""Typed checks of the data modules' arguments (``conf/data/*.yaml``), errors naming ``data.<key>``."""

from __future__ import annotations

import os
from typing import Any

from upp import validate

INT_MINIMUM: dict[str, int] = {
    "batch_size": 1,
    "num_workers": 0,
    "seed": 0,
    "n_obs_steps": 1,
    "horizon": 1,
    "image_height": 1,
    "image_width": 1,
    "train_size": 1,
    "val_size": 1,
}
"""Integer arguments and their smallest value."""


def check_data_args(**values: Any) -> None:
    """Reject data-module arguments of the wrong type or range: the integers of ``INT_MINIMUM``,
    ``val_fraction`` in [0, 1) and ``root`` a folder path (whether it exists is ``setup``'s check,
    so that configs can be built without the dataset)."""
    for name, value in values.items():
        if name in INT_MINIMUM:
            validate.integer(f"data.{name}", value, INT_MINIMUM[name])
        elif name == "val_fraction":
            validate.number("data.val_fraction", value, 0.0, below=1.0)
        elif name == "root":
            if not isinstance(value, str | os.PathLike) or not str(value).strip():
                raise ValueError(f"data.root must be a dataset folder, got {value!r}")
        else:
            raise TypeError(f"check_data_args has no check for {name!r}")
