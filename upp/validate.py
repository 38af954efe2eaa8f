"""Typed checks of config values, with errors that name the key as the user writes it.

Each returns the value as a plain Python number (Hydra hands over ints, floats, strings and
``None`` as written on the command line) or raises ValueError naming ``key``, the value and what
was expected. Booleans are not numbers here, although Python treats them as ints.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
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


def as_float_tuple(name: str, value: Any, length: int) -> tuple[float, ...]:
    """``value`` as a tuple of ``length`` finite floats, or a ValueError naming ``name``."""
    if isinstance(value, str) or not isinstance(value, Iterable):
        raise ValueError(f"{name} must be a sequence of {length} numbers, got {value!r}")
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be {length} numbers, got {value!r}") from err
    if len(out) != length or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be {length} finite numbers, got {value!r}")
    return out


def check_range(name: str, lo_hi: tuple[float, float]) -> None:
    """Reject an empty or reversed interval."""
    if not lo_hi[0] < lo_hi[1]:
        raise ValueError(f"{name} must be an interval (low < high), got {lo_hi!r}")


def check_positive(owner: object, *names: str) -> None:
    """Reject non-positive (or non-finite) scalar fields of ``owner``."""
    for name in names:
        value = getattr(owner, name)
        if isinstance(value, bool) or not (
            isinstance(value, int | float) and math.isfinite(value) and value > 0
        ):
            raise ValueError(f"{type(owner).__name__}.{name} must be a positive number, got {value!r}")
