"""Atomic multi-file commits: stage, fsync, journal, rename (meta last), and roll-forward recovery.

Why a journal: one episode touches several files (data parquet, one mp4 per camera, the episodes
table, tasks, stats, info.json). Each file is replaced by an atomic ``rename``, but a crash between
two renames would leave a mix of old and new files. So a commit

1. writes every new file under the staging folder and fsyncs it,
2. writes ``journal.json`` (the list of renames) atomically: once it exists the commit is decided,
3. renames the staged files over their targets in the given order (``meta/info.json`` last),
   fsyncing the folders,
4. deletes the journal.

A crash before step 2 leaves only staged files: the commit never happened and :func:`recover`
deletes them (an episode being written is dropped). A crash after step 2 is rolled forward by
:func:`recover`, which performs the remaining renames. Readers refuse a dataset whose journal
exists (see ``upp.data.reader``), so a half-applied commit never loads as valid.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path

from upp.data.layout import JOURNAL_NAME, STAGING_DIR
from upp.fileio import atomic_write_text

_JOURNAL_VERSION = 1


def fsync_path(path: Path) -> None:
    """Flush a file's (or a folder's) content to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class Transaction:
    """A set of files replaced together. Usage::

    tx = Transaction(root)
    tmp = tx.stage("data/chunk-000/file-000.parquet")  # write the new content to tmp
    ...
    tx.commit()
    """

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.staging = self.root / STAGING_DIR
        self.staging.mkdir(parents=True, exist_ok=True)
        self._moves: list[tuple[Path, str]] = []
        self._decided = False  # the journal is on disk
        self._done = False

    def stage(self, target: str) -> Path:
        """A fresh temporary path to write the new content of ``target`` (relative to the root) into.
        Targets are renamed in the order they were staged."""
        if self._done:
            raise RuntimeError("transaction already committed or aborted")
        if any(t == target for _, t in self._moves):
            raise ValueError(f"{target} staged twice in one transaction")
        tmp = self.staging / f"{uuid.uuid4().hex}{Path(target).suffix}"
        self._moves.append((tmp, target))
        return tmp

    def commit(self) -> None:
        """Make every staged file durable, then replace the targets (see the module docstring)."""
        if self._done:
            raise RuntimeError("transaction already committed or aborted")
        for tmp, target in self._moves:
            if not tmp.is_file():
                raise FileNotFoundError(f"staged file for {target} was never written ({tmp})")
            fsync_path(tmp)
        journal = {
            "version": _JOURNAL_VERSION,
            "moves": [[tmp.name, target] for tmp, target in self._moves],
        }
        _write_json_durable(self.staging / JOURNAL_NAME, journal)
        self._decided = True
        _apply(self.root, journal)
        self._done = True

    @property
    def decided(self) -> bool:
        """True once the journal is on disk (the commit will complete, now or at recovery)."""
        return self._decided

    def abort(self) -> None:
        """Delete the staged files if the commit was not decided yet; the targets are untouched.
        Once the journal exists the commit can only go forward (:func:`recover`), so this keeps
        the staged files."""
        if not self._decided:
            for tmp, _ in self._moves:
                tmp.unlink(missing_ok=True)
        self._done = True


def _write_json_durable(path: Path, obj: dict) -> None:
    atomic_write_text(path, json.dumps(obj))


def _apply(root: Path, journal: dict) -> None:
    """Perform the journal's renames (skipping those already done), then delete the journal."""
    staging = root / STAGING_DIR
    touched: set[Path] = set()
    for tmp_name, target in journal["moves"]:
        tmp, dst = staging / tmp_name, root / target
        if not tmp.exists():  # renamed before a crash
            if not dst.exists():
                raise RuntimeError(f"commit journal names {target} but neither it nor its staged copy exists")
            continue
        dst.parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp, dst)
        touched.add(dst.parent)
    for folder in touched:
        fsync_path(folder)
    (staging / JOURNAL_NAME).unlink()
    fsync_path(staging)


def recover(root: Path) -> bool:
    """Finish an interrupted commit (if its journal exists) and delete leftover staged files.
    Returns True if a commit was rolled forward."""
    staging = Path(root) / STAGING_DIR
    journal = staging / JOURNAL_NAME
    rolled = False
    if journal.exists():
        with open(journal) as f:
            content = json.load(f)
        if content.get("version") != _JOURNAL_VERSION:
            raise RuntimeError(f"{journal}: unknown journal version {content.get('version')!r}")
        _apply(Path(root), content)
        rolled = True
    if staging.is_dir():
        for leftover in staging.iterdir():
            if leftover.name.endswith(".lock"):
                continue
            if leftover.is_dir():
                shutil.rmtree(leftover)
            else:
                leftover.unlink()
    return rolled
