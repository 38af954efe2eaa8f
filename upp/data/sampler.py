"""Shuffling that depends only on (seed, epoch), so a run resumed from a checkpoint sees the same
batches as an uninterrupted one. Lightning calls ``set_epoch`` at every epoch start.

DataLoaders should also get their own ``generator`` (:func:`loader_generator`): otherwise every new
iterator draws its worker base seed from the global RNG, and when iterators are created (around
validation and checkpointing) changes the training noise that follows."""

from __future__ import annotations

from collections.abc import Iterator

import torch
from torch.utils.data import Sampler


class EpochShuffleSampler(Sampler[int]):
    """A permutation of ``range(n)`` drawn from ``seed + epoch``."""

    def __init__(self, n: int, seed: int = 0) -> None:
        if n <= 0:
            raise ValueError(f"cannot sample from an empty dataset (n={n})")
        self.n, self.seed, self.epoch = n, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.n

    def __iter__(self) -> Iterator[int]:
        g = torch.Generator().manual_seed(self.seed + self.epoch)
        return iter(torch.randperm(self.n, generator=g).tolist())


def loader_generator(seed: int) -> torch.Generator:
    """A DataLoader generator, so that iterators leave the global RNG alone."""
    return torch.Generator().manual_seed(int(seed))
