"""Shuffling that depends only on (seed, epoch), and a training DataLoader that Lightning
checkpoints with its place in the epoch, so that a resumed run sees the batches an uninterrupted
one would.

What a resume (``upp-train ckpt_path=...``) reproduces, with :class:`ResumableDataLoader` over an
:class:`EpochShuffleSampler` (the training loaders of both datamodules), on one device:

* exact, from any checkpoint upp-train writes (the epoch-end validation checkpoints a killed run
  resumes from, the ``last.ckpt`` of a run that stopped at ``max_steps`` in the middle of an epoch,
  checkpoints written at a training batch's end): the same batches in the same order and, with
  the RNG states :mod:`upp.lit` restores, the same flow times, noise and condition dropout, so the
  per-step training losses, weights, EMA, optimizer and schedule state and validation losses are
  bit for bit those of the uninterrupted run (same machine, threads and kernels: nondeterministic
  CUDA kernels are not made deterministic by a resume);
* not exact, labels only: Lightning's epoch number (``current_epoch``, the logged ``epoch``) is
  one higher after resuming from a checkpoint of a run that stopped mid-epoch (Lightning counts
  the rest of that epoch as a new one: a ``max_epochs`` limit counts it twice), and the logger's
  step of the resumed rows can be one higher (Lightning's own step counter); the data is not
  affected;
* not restored: a checkpoint written before this loader existed has no loader state, and the
  interrupted epoch restarts from its first batch (weights, optimizer, step, EMA are restored);
  with several devices Lightning substitutes a distributed sampler, and a mid-epoch resume
  restarts the epoch too (with a warning); with ``limit_train_batches`` the loader does not know
  where Lightning cut an epoch short, and a resume continues that epoch.

DataLoaders should also get their own ``generator`` (:func:`loader_generator`): otherwise every new
iterator draws its worker base seed from the global RNG, and when iterators are created (around
validation and checkpointing) changes the training noise that follows."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from typing import Any

import torch
from torch.utils.data import DataLoader, Sampler


class EpochShuffleSampler(Sampler[int]):
    """A permutation of ``range(n)`` drawn from ``seed + epoch``.

    :meth:`resume` makes the next iteration start part-way into an epoch's permutation.
    """

    def __init__(self, n: int, seed: int = 0) -> None:
        if n <= 0:
            raise ValueError(f"cannot sample from an empty dataset (n={n})")
        self.n, self.seed, self.epoch = n, seed, 0
        self._start = 0

    def set_epoch(self, epoch: int) -> None:
        epoch = int(epoch)
        if epoch != self.epoch:
            self._start = 0  # a resume point belongs to its epoch
        self.epoch = epoch

    def resume(self, epoch: int, start: int) -> None:
        """Make the next iteration epoch ``epoch``'s permutation from its ``start``-th index on."""
        if not 0 <= int(start) <= self.n:
            raise ValueError(f"resume start must be in [0, {self.n}], got {start}")
        self.epoch, self._start = int(epoch), int(start)

    def __len__(self) -> int:
        return self.n

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed + self.epoch)
        start, self._start = self._start, 0
        return iter(torch.randperm(self.n, generator=g)[start:].tolist())


class ResumableDataLoader(DataLoader):
    """A training DataLoader that knows its place in the data, and keeps it across a resume.

    It numbers its epochs itself: an iteration that hands out a batch is one epoch, the next
    iteration is the next epoch (the first one starts at the epoch Lightning set on the sampler).
    ``state_dict()`` (the epoch and the number of batches handed out in it) is saved by Lightning
    with the fit loop, and on resume ``load_state_dict`` makes the next iteration continue there:
    the batches already trained on are skipped at the sampler (nothing is loaded for them), so batch
    ``k`` of the resumed run is batch ``k`` of the uninterrupted one. Lightning's own epoch count is
    not used for this: after a resume from a checkpoint written at an epoch's end (the validation
    checkpoints) Lightning 2.6 passes every later epoch one too many to ``set_epoch``, and after a
    resume from a run that stopped mid-epoch it considers that epoch finished.

    Each iteration's plan (epoch, start) is made when its first batch is requested, after Lightning
    has set up the epoch; workers are started then too. With non-persistent workers the loader's
    ``generator`` is reseeded from (its seed, epoch) first, so worker seeds depend on the epoch
    only (persistent workers are started once, by the first iteration, in a resumed run as well).

    Needs an :class:`EpochShuffleSampler`; with any other sampler (e.g. the distributed one
    Lightning substitutes on several devices) it is a plain DataLoader and a mid-epoch resume
    restarts the epoch, with a warning.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._epoch: int | None = None  # the epoch of the latest iteration (None: none yet)
        self._served = 0  # batches of that epoch handed out (skipped ones included)
        self._resume_at: tuple[int, int] | None = None
        self._generator_seed = self.generator.initial_seed() if self.generator is not None else None

    def __iter__(self) -> Iterator[Any]:
        return self._batches()

    def _plan(self) -> tuple[int, int]:
        """(epoch, batches to skip) of the iteration that is starting."""
        sampler = self.sampler
        if self._resume_at is not None:
            plan, self._resume_at = self._resume_at, None
            return plan
        if self._epoch is None:
            return (sampler.epoch if isinstance(sampler, EpochShuffleSampler) else 0), 0
        return self._epoch + 1, 0

    def _batches(self) -> Iterator[Any]:
        epoch, skip = self._plan()
        self._epoch, self._served = epoch, skip
        if isinstance(self.sampler, EpochShuffleSampler):
            self.sampler.resume(epoch, min(skip * int(self.batch_size or 1), len(self.sampler)))
        if self._generator_seed is not None and not self.persistent_workers:
            self.generator.manual_seed(self._generator_seed + epoch)
        for batch in super().__iter__():
            self._served += 1
            yield batch

    def state_dict(self) -> dict[str, int]:
        if self._epoch is None:
            epoch = self.sampler.epoch if isinstance(self.sampler, EpochShuffleSampler) else 0
            return {"epoch": int(epoch), "batches": 0}
        return {"epoch": self._epoch, "batches": self._served}

    def load_state_dict(self, state: dict[str, int]) -> None:
        epoch, batches = int(state["epoch"]), int(state["batches"])
        if batches >= len(self):  # saved once that epoch was over: the next one starts afresh
            epoch, batches = epoch + 1, 0
        if batches and not isinstance(self.sampler, EpochShuffleSampler):
            warnings.warn(
                f"cannot resume a {type(self.sampler).__name__} mid-epoch: the interrupted epoch "
                "restarts from its first batch",
                stacklevel=2,
            )
            batches = 0
        self._resume_at = (epoch, batches)


def loader_generator(seed: int) -> torch.Generator:
    """A DataLoader generator, so that iterators leave the global RNG alone."""
    return torch.Generator().manual_seed(int(seed))
