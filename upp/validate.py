"""Typed checks of config values, with errors that name the key as the user writes it.

Each returns the value as a plain Python number (Hydra hands over ints, floats, strings and
``None`` as written on the command line) or raises ValueError naming ``key``, the value and what
was expected. Booleans are not numbers here, although Python treats them as ints.
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any, NoReturn


def _fail(key: str, kind: str, bounds: list[str], value: Any) -> NoReturn:
    expected = " and ".join(bounds)
    raise ValueError(f"{key} must be {kind}{' ' + expected if expected else ''}, got {value!r}")


def integer(key: str, value: Any, minimum: int | None = None) -> int:
    """``value`` as an int >= ``minimum`` (no bound when None)."""
    bounds = [f">= {minimum}"] if minimum is not None else []
    if (
        isinstance(value, bool)
        or not isinstance(value, Integral)
        or (minimum is not None and value < minimum)
    ):
        _fail(key, "an integer", bounds, value)
    return int(value)


def number(
    key: str, value: Any, minimum: float | None = None, *, positive: bool = False, below: float | None = None
) -> float:
    """``value`` as a finite float, > 0 when ``positive``, >= ``minimum`` and < ``below`` when given."""
    bounds = ["> 0"] if positive else []
    bounds += [f">= {minimum}"] if minimum is not None else []
    bounds += [f"< {below}"] if below is not None else []
    try:
        v = float(value) if isinstance(value, Real) and not isinstance(value, bool) else math.nan
    except OverflowError:  # an int too large for a float
        v = math.nan
    if (
        not math.isfinite(v)
        or (positive and v <= 0)
        or (minimum is not None and v < minimum)
        or (below is not None and v >= below)
    ):
        _fail(key, "a finite number", bounds, value)
    return v
