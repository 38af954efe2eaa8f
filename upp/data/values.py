"""Check the values a data parquet file stores against ``meta/info.json``: every non-video feature
holds ``prod(shape)`` values a row, and every floating-point value is finite.

Why: a NaN in one action row or a declared shape that disagrees with the stored rows passes every
structural check (row counts, frame indices, timestamps) and would otherwise surface only later, as
NaN normalization statistics, a NaN validation loss or arrays of the wrong width, naming no file
or row. The checks run over whole columns (pyarrow / numpy), so they stay cheap on large files,
and name the first few offending rows (episode, frame) and how many there are.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

MAX_LISTED = 5  # offending rows named in a message; the rest are counted
_NOT_IN_PARQUET = ("video", "image")


def value_problems(table: pa.Table, features: Mapping[str, Mapping[str, Any]]) -> str | None:
    """What is wrong with the feature columns of ``table`` (a whole data file, with its
    ``episode_index`` and ``frame_index`` columns), or None: rows of another width than
    ``features[key]["shape"]`` declares, else rows holding NaN, inf or null."""
    columns = [
        k for k, ft in features.items() if ft["dtype"] not in _NOT_IN_PARQUET and k in table.column_names
    ]
    leaves = {key: _leaves(table.column(key).combine_chunks()) for key in columns}
    problems = [
        p
        for key in columns
        if (p := _shape_problem(table, key, list(features[key]["shape"]), leaves[key][0]))
    ]
    if not problems:  # naming a value's position needs rows of the declared width
        problems = [p for key in columns if (p := _finite_problem(table, key, *leaves[key]))]
    return "; ".join(problems) or None


def _is_list(t: pa.DataType) -> bool:
    return pa.types.is_list(t) or pa.types.is_large_list(t) or pa.types.is_fixed_size_list(t)


def _leaves(column: pa.Array) -> tuple[np.ndarray, pa.Array, bool]:
    """The row of every leaf value of a (possibly nested) list column, the leaf values, and
    whether the column is a list column; a scalar column is its own leaves, one a row."""
    rows, is_list = np.arange(len(column)), _is_list(column.type)
    while _is_list(column.type):
        rows = rows[pc.list_parent_indices(column).to_numpy()]
        column = pc.list_flatten(column)
    return rows, column, is_list


def _where(table: pa.Table, rows: np.ndarray) -> list[str]:
    """``episode E frame F`` of the first :data:`MAX_LISTED` of ``rows``."""
    take = pa.array(rows[:MAX_LISTED])
    episodes = table.column("episode_index").take(take).to_pylist()
    frames = table.column("frame_index").take(take).to_pylist()
    return [f"episode {e} frame {f}" for e, f in zip(episodes, frames, strict=True)]


def _rows(n_bad: int, n: int, items: list[str]) -> str:
    """``K of N rows: ...`` naming the first :data:`MAX_LISTED` offending rows."""
    first = f"the first {MAX_LISTED}: " if n_bad > MAX_LISTED else ""
    return f"{n_bad} of {n} rows: {first}{', '.join(items[:MAX_LISTED])}"


def _shape_problem(table: pa.Table, key: str, shape: list[int], rows: np.ndarray) -> str | None:
    """The rows of ``key`` that do not hold ``prod(shape)`` values, or None."""
    want = math.prod(shape)
    widths = np.bincount(rows, minlength=table.num_rows)
    bad = np.flatnonzero(widths != want)
    if len(bad) == 0:
        return None
    held = " or ".join(str(w) for w in np.unique(widths[bad])[:MAX_LISTED])
    n = table.num_rows
    which = f"all {n} rows" if len(bad) == n else _rows(len(bad), n, _where(table, bad))
    return (
        f"column {key!r}: meta/info.json declares shape {shape} ({want} values a row) but the stored "
        f"rows hold {held} ({which})"
    )


def _finite_problem(
    table: pa.Table, key: str, rows: np.ndarray, leaves: pa.Array, is_list: bool
) -> str | None:
    """The rows of ``key`` holding NaN, inf or null, or None (non-numeric columns pass)."""
    if not (pa.types.is_floating(leaves.type) or (pa.types.is_integer(leaves.type) and leaves.null_count)):
        return None  # integers without nulls are finite; strings and booleans have nothing to check
    values = leaves.to_numpy(zero_copy_only=False).astype(np.float64, copy=False)
    bad_leaf = ~np.isfinite(values)
    if leaves.null_count:
        bad_leaf |= leaves.is_null().to_numpy(zero_copy_only=False)
    if not bad_leaf.any():
        return None
    bad_rows, first_bad = np.unique(rows[bad_leaf], return_index=True)  # first bad leaf of each row
    shown = np.flatnonzero(bad_leaf)[first_bad[:MAX_LISTED]]
    row_start = np.searchsorted(rows, rows[shown])  # leaves run row by row
    items = []
    for where, leaf, start in zip(_where(table, bad_rows), shown, row_start, strict=True):
        name = f"{key}[{leaf - start}]" if is_list else key
        value = "null" if not leaves[int(leaf)].is_valid else str(values[leaf])
        items.append(f"{where} ({name} = {value})")
    return (
        f"column {key!r} holds non-finite values in {_rows(len(bad_rows), table.num_rows, items)}; "
        "every value must be a finite number"
    )
