"""EpochShuffleSampler and ResumableDataLoader: the batches of a loader restored from its state
continue those of the uninterrupted loader, whatever epoch numbers Lightning passes."""

from __future__ import annotations

import itertools

import pytest
import torch
from torch.utils.data import Dataset

from upp.data.sampler import EpochShuffleSampler, ResumableDataLoader, loader_generator


class _Indices(Dataset):
    def __init__(self, n: int) -> None:
        self.n = n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> int:
        return i


class _Seeds(_Indices):
    """Item: the worker's torch seed (what a worker-side random augmentation would draw from)."""

    def __getitem__(self, i: int) -> int:
        return torch.initial_seed()


def _loader(n: int = 20, batch_size: int = 4, dataset: Dataset | None = None, **kw) -> ResumableDataLoader:
    return ResumableDataLoader(
        dataset if dataset is not None else _Indices(n),
        batch_size=batch_size,
        sampler=EpochShuffleSampler(n, seed=3),
        drop_last=True,
        generator=loader_generator(3),
        **kw,
    )


def _epochs(loader: ResumableDataLoader, count: int) -> list[list[int]]:
    return [[b.tolist() for b in loader] for _ in range(count)]


def test_permutation_depends_on_seed_and_epoch_only():
    s = EpochShuffleSampler(10, seed=1)
    first = list(s)
    assert sorted(first) == list(range(10)) and list(s) == first
    s.set_epoch(1)
    assert list(s) != first
    s.resume(0, 4)
    assert list(s) == first[4:]  # once
    assert list(s) == first
    with pytest.raises(ValueError):
        s.resume(0, 11)


def test_loader_numbers_its_own_epochs():
    straight = _epochs(_loader(), 4)
    assert len({tuple(map(tuple, e)) for e in straight}) == 4  # a new permutation every epoch
    # Lightning's set_epoch places the first iteration only; later ones follow the loader's count
    # (after some resumes Lightning passes one epoch too many).
    other = _loader()
    other.sampler.set_epoch(2)
    assert _epochs(other, 1) == straight[2:3]
    other.sampler.set_epoch(9)
    assert _epochs(other, 1) == straight[3:4]


@pytest.mark.parametrize("stop", [0, 2, 5, 6, 10])  # batches handed out before the state is taken
def test_restored_loader_continues_the_uninterrupted_one(stop: int):
    straight = list(itertools.chain.from_iterable(_epochs(_loader(), 3)))  # 5 batches per epoch
    first = _loader()
    seen, it = [], iter(first)
    for _ in range(stop):
        try:
            seen.append(next(it).tolist())
        except StopIteration:
            it = iter(first)
            seen.append(next(it).tolist())
    state = first.state_dict()
    resumed = _loader()
    resumed.sampler.set_epoch(7)  # whatever Lightning says: the state decides
    resumed.load_state_dict(state)
    iter(resumed)  # an iteration that never hands out a batch does not count
    rest = list(itertools.chain.from_iterable(_epochs(resumed, 3)))
    assert seen + rest[: 15 - stop] == straight


def test_non_persistent_worker_seeds_depend_on_the_epoch_only():
    def seeds(loader: ResumableDataLoader, epochs: int) -> list[list[int]]:
        return [sorted({int(s) for b in loader for s in b}) for _ in range(epochs)]

    kw = dict(n=8, dataset=_Seeds(8), num_workers=1, persistent_workers=False)
    straight = seeds(_loader(**kw), 3)
    assert len({tuple(s) for s in straight}) == 3
    resumed = _loader(**kw)
    resumed.load_state_dict({"epoch": 0, "batches": 2})  # epoch 0 over: continue with epoch 1
    assert seeds(resumed, 2) == straight[1:]


def test_other_samplers_restart_the_epoch_with_a_warning():
    loader = ResumableDataLoader(_Indices(8), batch_size=2, shuffle=False)
    with pytest.warns(UserWarning, match="restarts"):
        loader.load_state_dict({"epoch": 0, "batches": 1})
    assert [b.tolist() for b in loader] == [[0, 1], [2, 3], [4, 5], [6, 7]]
