"""The ``meta/episodes/chunk-XXX/file-XXX.parquet`` table, kept with one schema across its files.

Readers (LeRobot's among them, through HF ``datasets``) load all episodes files as one table and
refuse files whose schemas differ. So every file is written with the same arrow schema; when a new
episode brings a column the dataset did not have (e.g. upp's ``upp/scene_seed`` appended to a
dataset recorded by LeRobot), every episodes file is rewritten with the widened schema.
"""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from upp.data import layout


def _table(rows: list[dict], schema: pa.Schema | None) -> pa.Table:
    """Rows (dicts) -> table; with ``schema`` the columns follow it (missing ones become nulls)."""
    names: dict[str, None] = dict.fromkeys(schema.names) if schema is not None else {}
    for r in rows:
        names.update(dict.fromkeys(r))
    arrays = {}
    for name in names:
        typ = schema.field(name).type if schema is not None and name in schema.names else None
        if typ is not None and pa.types.is_null(typ):
            typ = None  # let the values decide; unify_schemas promotes null to their type
        arrays[name] = pa.array([r.get(name) for r in rows], type=typ)
    return pa.table(arrays)


class EpisodesTable:
    """All episode rows of a dataset, grouped by the file that holds them."""

    def __init__(
        self, files: dict[tuple[int, int], list[dict]] | None = None, schema: pa.Schema | None = None
    ):
        self.files: dict[tuple[int, int], list[dict]] = files or {}
        self.schema = schema

    @classmethod
    def load(cls, root: Path) -> EpisodesTable:
        files: dict[tuple[int, int], list[dict]] = {}
        schema = None
        for path in sorted((root / layout.EPISODES_DIR).glob("*/*.parquet")):
            table = pq.read_table(path)
            schema = table.schema if schema is None else pa.unify_schemas([schema, table.schema])
            chunk = int(path.parent.name.removeprefix("chunk-"))
            file = int(path.stem.removeprefix("file-"))
            files[(chunk, file)] = table.to_pylist()
        return cls(files, schema)

    @property
    def last_file(self) -> tuple[int, int]:
        return max(self.files) if self.files else (0, 0)

    @property
    def last_row(self) -> dict | None:
        return self.files[self.last_file][-1] if self.files else None

    def with_row(
        self, row: dict, max_file_mb: float, chunks_size: int
    ) -> tuple[EpisodesTable, tuple[int, int], dict[tuple[int, int], pa.Table]]:
        """A new table with ``row`` appended (to a new file if the last one would exceed
        ``max_file_mb``), the file it went to, and the tables of every file that must be written."""
        file = self.last_file
        rows = self.files.get(file, [])
        if rows and len(json.dumps(rows[-1], default=str)) * (len(rows) + 1) / 2**20 >= max_file_mb:
            file, rows = layout.next_file(*file, chunks_size), []
        row = {**row, "meta/episodes/chunk_index": file[0], "meta/episodes/file_index": file[1]}
        files = {**self.files, file: [*rows, row]}
        inferred = _table(files[file], self.schema).schema
        schema = (
            inferred
            if self.schema is None
            else pa.unify_schemas([self.schema, inferred], promote_options="permissive")
        )
        changed = files if self.schema is not None and not schema.equals(self.schema) else {file: files[file]}
        tables = {f: _table(r, schema).cast(schema) for f, r in changed.items()}
        return EpisodesTable(files, schema), file, tables
