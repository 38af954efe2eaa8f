"""Append-only episode records: an evaluation keeps every finished episode, whatever stops it.

``episodes_<suite>.jsonl`` starts with one header line (what was evaluated: the policy file's
sha256, the suite, prompts, noise seed, overrides, guard) and then holds one JSON line per finished
episode, flushed and fsynced as it ends. Run again on the same output directory, an evaluation
reads the file back and runs only the missing episodes; a header that differs (another policy or
other settings) is refused rather than mixed into one result.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

KEY_FIELDS = ("setting", "seed", "prompt_kind", "group")
"""The fields that identify an episode of a suite."""


def episode_key(record_or_spec: Mapping[str, Any]) -> tuple:
    """(setting, seed, prompt_kind, group) of a record or of ``dataclasses.asdict(EpisodeSpec)``."""
    return tuple(record_or_spec[k] for k in KEY_FIELDS)


class EpisodeLog:
    """The JSONL file of one evaluation's finished episodes (see the module docstring)."""

    def __init__(self, path: str | os.PathLike, header: Mapping[str, Any]) -> None:
        self.path = Path(path)
        self.header = json.loads(json.dumps(dict(header), default=str))  # as it reads back
        self.records: dict[tuple, dict[str, Any]] = {}
        if self.path.is_file() and self.path.stat().st_size:
            self._read()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._append({"header": self.header})

    def _read(self) -> None:
        text = self.path.read_text()
        if not text.endswith("\n"):  # a line cut short by a kill mid-write: that episode runs again
            text = text[: text.rfind("\n") + 1]
            with self.path.open("r+") as f:
                f.truncate(len(text.encode()))
        lines = text.splitlines()
        try:
            first = json.loads(lines[0])["header"]
        except (json.JSONDecodeError, KeyError, TypeError, IndexError):
            raise ValueError(f"{str(self.path)!r} does not start with an evaluation header line") from None
        differ = sorted(k for k in set(first) | set(self.header) if first.get(k) != self.header.get(k))
        if differ:
            raise ValueError(
                f"{str(self.path)!r} holds episodes of another evaluation (differs in {differ}: "
                f"{ {k: first.get(k) for k in differ} } there, { {k: self.header.get(k) for k in differ} } now); "
                "use another output_dir"
            )
        for i, line in enumerate(lines[1:], start=2):
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                raise ValueError(f"{str(self.path)!r} line {i} is not JSON") from None
            self.records[episode_key(record)] = record

    def _append(self, obj: Mapping[str, Any]) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps(obj, default=str) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def add(self, record: Mapping[str, Any]) -> None:
        """Keep a finished episode (on disk before this returns)."""
        record = dict(record)
        self._append(record)
        self.records[episode_key(record)] = record
