"""Shipped policies: trained weights that come with the package, loaded by a short name.

Each shipped policy is a folder ``upp/weights/<name>/`` (package data: a plain ``pip install .``
has it) holding

    policy.ckpt    weights-only checkpoint: the EMA weights and the run config that
                   :func:`upp.checkpoint.load_policy` rebuilds the policy from (no optimizer state)
    policy.pt      its TorchScript export (:mod:`upp.export`)
    MODEL_CARD.md  data, steps, commit, the command that made it, its evaluation with intervals
    golden.json    the files' sha256, the first chunk for documented inputs and the outcome of a few
                   fixed episodes (tests/test_shipped_policies.py reproduces them)

Wherever a policy file is loaded (``upp-eval checkpoint=...``, ``upp-export``, ``takeover.checkpoint``,
:func:`upp.runtime.loading.load_policy_file`, ``scripts/deploy_exported.py``), a value that is not an
existing path may name a shipped policy: ``NAME`` or ``NAME.ckpt`` is its checkpoint, ``NAME.pt`` its
export. An existing path always wins over a name. ``python -m upp.weights`` (``upp-weights``) lists
them with their headline figures; ``scripts/ship_policy.py`` makes one from a training run.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

SHIPPED_DIR = Path(__file__).resolve().parent
CKPT_FILE = "policy.ckpt"
EXPORT_FILE = "policy.pt"
GOLDEN_FILE = "golden.json"
CARD_FILE = "MODEL_CARD.md"
MAX_FILE_BYTES = 10_000_000
"""Largest file a shipped policy may have (10 MB): the files live in git."""

_SUFFIXES = {".ckpt": CKPT_FILE, ".pt": EXPORT_FILE}


def shipped_names() -> list[str]:
    """The names of the shipped policies (folders of ``upp/weights`` with a ``golden.json``)."""
    return sorted(
        p.name for p in SHIPPED_DIR.iterdir() if not p.name.startswith(".") and (p / GOLDEN_FILE).is_file()
    )


def shipped_dir(name: str) -> Path:
    """The folder of the shipped policy ``name``; KeyError listing the shipped names if unknown."""
    if name not in shipped_names():
        raise KeyError(f"no shipped policy {name!r}; shipped: {_listing()}")
    return SHIPPED_DIR / name


def golden(name: str) -> dict[str, Any]:
    """The ``golden.json`` of the shipped policy ``name``."""
    return json.loads((shipped_dir(name) / GOLDEN_FILE).read_text(encoding="utf-8"))


def _listing() -> str:
    names = shipped_names()
    return ", ".join(names) if names else "none"


def _split(value: str) -> tuple[str, str]:
    """``NAME`` / ``NAME.ckpt`` -> (NAME, policy.ckpt); ``NAME.pt`` -> (NAME, policy.pt)."""
    for suffix, file in _SUFFIXES.items():
        if value.endswith(suffix):
            return value[: -len(suffix)], file
    return value, CKPT_FILE


def resolve_policy_path(value: str | os.PathLike) -> Path:
    """The policy file ``value`` means: an existing path as it is, else a shipped policy's file.

    ``NAME`` or ``NAME.ckpt`` is the shipped checkpoint of ``NAME``, ``NAME.pt`` its TorchScript
    export. A value that is neither an existing path nor a shipped name raises FileNotFoundError
    naming the shipped policies.
    """
    path = Path(value)
    if path.exists():
        return path
    text = str(value)
    name, file = _split(text)
    is_bare = os.sep not in text and "/" not in text and (os.altsep is None or os.altsep not in text)
    if is_bare and name in shipped_names():
        return SHIPPED_DIR / name / file
    what = "is no shipped policy name either" if is_bare else "is not a shipped name (those have no '/')"
    raise FileNotFoundError(
        f"policy file {text!r} does not exist and {what}; shipped policies: {_listing()} "
        "(NAME or NAME.ckpt loads its checkpoint, NAME.pt its TorchScript export; "
        "`python -m upp.weights` lists them)"
    )


def shipped_name_of(path: str | os.PathLike) -> str | None:
    """The shipped policy a resolved path belongs to, or None."""
    try:
        rel = Path(path).resolve().relative_to(SHIPPED_DIR)
    except ValueError:
        return None
    return rel.parts[0] if len(rel.parts) == 2 and rel.parts[0] in shipped_names() else None


def headline(name: str) -> str:
    """One line per task of the shipped policy's recorded evaluation: ``task k/n = p% [lo, hi]``."""
    ev = golden(name).get("evaluation") or {}
    parts = [
        f"{task} {100 * t['rate']:.0f}% [{100 * t['ci95'][0]:.0f}, {100 * t['ci95'][1]:.0f}]"
        for task, t in ev.get("tasks", {}).items()
    ]
    where = f"{ev.get('suite', '?')}, {ev.get('episodes_per_task', '?')} episodes per task"
    return f"{where}: " + ", ".join(parts) if parts else "no evaluation recorded"


def describe_shipped() -> str:
    """The listing of ``python -m upp.weights``: every shipped policy, its files and its figures."""
    names = shipped_names()
    if not names:
        return "no shipped policies"
    lines = []
    for name in names:
        g = golden(name)
        folder = SHIPPED_DIR / name
        files = ", ".join(
            f"checkpoint={load} ({f}, {(folder / f).stat().st_size / 1e6:.1f} MB)"
            for load, f in ((name, CKPT_FILE), (f"{name}.pt", EXPORT_FILE))
            if (folder / f).is_file()
        )
        lines += [
            f"{name}: {g.get('summary', '')}",
            f"  evaluation  {headline(name)}",
            f"  load as     {files}",
            f"  model card  {folder / CARD_FILE}",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m upp.weights`` / ``upp-weights``: list the shipped policies."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="upp-weights", description="List the shipped policies (load one with checkpoint=NAME)."
    )
    parser.add_argument("--card", metavar="NAME", help="print the model card of NAME")
    args = parser.parse_args(argv)
    if args.card:
        print((shipped_dir(args.card) / CARD_FILE).read_text(encoding="utf-8"))
    else:
        print(describe_shipped())
    return 0
