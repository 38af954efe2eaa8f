"""How a batch's images travel: written once into reused buffers, never copied again.

- main process (``num_workers=0``): :class:`BufferPool`, plain tensors reused once nothing
  references their last batch;
- DataLoader worker: :class:`SharedBufferRing`, reused shared-memory slots. A slot's storage reaches
  the main process once and stays mapped there; later batches only name the slot
  (:class:`LeasedFrames`), and a finalizer in the main process hands the slot back when the last
  tensor over it is gone. The worker never waits: when every slot is out it falls back to fresh
  shared memory. Small tensors travel by value (:class:`SentByValue`), not one file descriptor each.

Split out of ``upp.data.windows`` (which decides *what* a window holds); this module decides *how*
its bytes move. Costs measured in ``scripts/bench_data.py``.
"""

from __future__ import annotations

import os
import secrets
import sys
import weakref
from typing import Protocol

import numpy as np
import torch

from upp.data.cache import FrameCache


class ImageBuffers(Protocol):
    """Where a batch's images are written (see :func:`gather_frames`)."""

    def take(self, shape: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor | LeasedFrames]:
        """A uint8 tensor of ``shape`` to write into, and the value the batch holds for it."""
        ...


class FreshBuffers:
    """New memory for every batch (single samples: ``WindowDataset.__getitem__``)."""

    def take(self, shape: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        out = torch.empty(shape, dtype=torch.uint8)
        return out, out


FRESH_BUFFERS = FreshBuffers()


class BufferPool:
    """Image batch buffers of the main process, reused once nothing references them any more.

    Why: writing into fresh memory costs a page fault per 4 kB, about half the time of a batch
    gather; reusing a buffer avoids it. A buffer is handed out again only when its CPython
    reference count shows that no tensor, view or storage made from it is alive (a tensor made by
    ``torch.from_numpy`` holds a reference to the array), so a caller never sees its batch
    overwritten.
    """

    def __init__(self, per_shape: int = 6) -> None:
        self.per_shape = per_shape
        self._buffers: dict[tuple[int, ...], list[np.ndarray]] = {}

    def get(self, shape: tuple[int, ...]) -> np.ndarray:
        pool = self._buffers.setdefault(tuple(shape), [])
        for buf in pool:
            if sys.getrefcount(buf) == 3:  # held only by the pool, this loop and getrefcount
                return buf
        buf = np.empty(shape, dtype=np.uint8)
        if len(pool) < self.per_shape:
            pool.append(buf)
        return buf

    def take(self, shape: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor]:
        out = torch.from_numpy(self.get(shape))
        return out, out


class SharedBufferRing:
    """Shared-memory image buffers of one DataLoader worker, reused once the main process has
    dropped every tensor made from them.

    Why: a worker's batch must be in shared memory to reach the main process without a copy, but
    fresh shared memory costs a page fault (and the kernel zeroing the page) per 4 kB, and passing
    a file descriptor per tensor and mapping it costs the main process as much as a gather. So
    each buffer (slot) is created once, its storage reaches the main process once (which keeps it
    mapped, :data:`_MAPPED`), and later batches name only the slot. Measured (240x320, T_obs 2,
    batch 32, 2 cores): CPU per batch 40 ms -> 6.5 ms in the worker, 7.5 ms -> 0.9 ms in the main
    process.

    Hand-back: a slot given to the main process is leased, its flag in a small shared array is 1,
    until the main process's last tensor over it is freed; a finalizer there (:func:`_lease`) then
    sets it back to 0. The worker writes only into slots whose flag is 0, so a batch is never
    overwritten while referenced; when all ``per_shape`` slots of a shape are out (a consumer
    holding many batches) it uses fresh shared memory, so it never waits. The flag goes 0 -> 1
    only in the worker and 1 -> 0 only in the main process, which got the batch through a pipe
    after the worker wrote it (a system call: the image writes are visible first).
    """

    def __init__(self, per_shape: int = 12, capacity: int = 64) -> None:
        self.per_shape, self.pid = per_shape, os.getpid()
        self.token = (self.pid, secrets.token_hex(8))  # names this ring in the main process
        self.flags = torch.zeros(capacity, dtype=torch.uint8).share_memory_()  # (capacity,) 1 = leased
        self._flags = self.flags.numpy()  # the same memory, for fast scalar access
        self._buffers: list[torch.Tensor] = []  # slot -> shared uint8 tensor
        self._slots: dict[tuple[int, ...], list[int]] = {}  # shape -> its slots
        self._sent: set[int] = set()  # slots whose storage the main process has been sent

    def take(self, shape: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor | LeasedFrames]:
        slots = self._slots.setdefault(tuple(shape), [])
        free = [s for s in slots if self._flags[s] == 0]
        if free:
            slot = free[0]
        elif len(slots) < self.per_shape and len(self._buffers) < len(self.flags):
            slot = len(self._buffers)
            self._buffers.append(_new_shared(shape))
            slots.append(slot)
        else:
            out = _new_shared(shape)
            return out, out
        self._flags[slot] = 1
        return self._buffers[slot], LeasedFrames(self, slot)

    def lease_args(self, slot: int) -> tuple:
        """What a lease of ``slot`` pickles into: the storages only the first time (pickling runs
        in the worker's queue thread, in the order the main process unpickles)."""
        if slot in self._sent:
            return (self.token, slot, None, None)
        self._sent.add(slot)
        return (self.token, slot, self._buffers[slot], self.flags)


class LeasedFrames:
    """A worker's batch images in slot ``slot`` of its :class:`SharedBufferRing`. Pickled to the
    main process (by the DataLoader) it becomes a plain uint8 tensor over the same shared memory,
    whose release hands the slot back to the worker."""

    __slots__ = ("ring", "slot")

    def __init__(self, ring: SharedBufferRing, slot: int) -> None:
        self.ring, self.slot = ring, slot

    @property
    def tensor(self) -> torch.Tensor:
        """The images, for code that reads the batch inside the worker."""
        return self.ring._buffers[self.slot]

    def __reduce__(self) -> tuple:
        return _lease, self.ring.lease_args(self.slot)


class SentByValue:
    """A small tensor that a worker sends as bytes in the pickle. Why: the DataLoader would move it
    into new shared memory and pass a file descriptor (over a socket) per tensor, which costs more
    than the bytes for tensors of a few kB."""

    __slots__ = ("tensor",)

    def __init__(self, tensor: torch.Tensor) -> None:
        self.tensor = tensor

    def __reduce__(self) -> tuple:
        return torch.from_numpy, (self.tensor.numpy(),)


# Main process: ring token -> (flags, slot -> mapped tensor) of the worker rings that sent batches.
_MAPPED: dict[tuple[int, str], tuple[torch.Tensor, dict[int, torch.Tensor]]] = {}


def _lease(
    token: tuple[int, str], slot: int, tensor: torch.Tensor | None, flags: torch.Tensor | None
) -> torch.Tensor:
    """Unpickling :class:`LeasedFrames` in the main process: slot ``slot`` of ring ``token`` (its
    storage and the ring's flags come with the slot's first lease, and stay mapped) as a tensor
    that holds a numpy array over the slot (``torch.from_numpy``), so that the array dies with the
    last tensor, view or storage made from it; its finalizer then marks the slot free. The
    finalizer acts only in the process that unpickled the batch (not in a forked child, nor at
    exit)."""
    if tensor is not None:
        if token not in _MAPPED:
            _forget_exited_workers()
            _MAPPED[token] = (flags, {})
        _MAPPED[token][1][slot] = tensor
    ring_flags, mapped = _MAPPED.get(token, (None, {}))
    if slot not in mapped:
        raise RuntimeError(
            f"a batch names slot {slot} of worker ring {token}, whose storage this process "
            f"(pid {os.getpid()}) never received: worker batches must be unpickled by one process, in order"
        )
    array = mapped[slot].numpy()
    out = torch.from_numpy(array)
    weakref.finalize(array, _hand_back, ring_flags, slot, os.getpid()).atexit = False
    return out


def _forget_exited_workers() -> None:
    """Unmap the rings of workers that have exited (slots still leased stay mapped by their
    tensors until released)."""
    for token in list(_MAPPED):
        try:
            os.kill(token[0], 0)  # signal 0: only asks whether the process exists
        except (ProcessLookupError, PermissionError):  # gone (or its pid reused by another user)
            del _MAPPED[token]


def _new_shared(shape: tuple[int, ...]) -> torch.Tensor:
    """An uninitialized uint8 tensor in shared memory (no copy, unlike ``share_memory_``)."""
    storage = torch.UntypedStorage._new_shared(int(np.prod(shape)))
    return torch.empty(0, dtype=torch.uint8).set_(storage).view(shape)


def _hand_back(flags: torch.Tensor, slot: int, pid: int) -> None:
    if os.getpid() == pid:
        flags[slot] = 0


def gather_frames(
    cache: FrameCache, rows: np.ndarray, lead: tuple[int, ...], buffers: ImageBuffers
) -> torch.Tensor | LeasedFrames:
    """``cache[rows]`` (uint8) shaped ``(*lead, 3, H, W)``, written straight into a buffer from
    ``buffers``: the only copy of the frames. ``mode="clip"`` because numpy buffers the output of a
    ``take`` with ``mode="raise"`` (a second copy, double the time); ``rows`` are in range."""
    out, value = buffers.take((*lead, *cache.shape[1:]))
    np.take(cache.array, rows, axis=0, out=out.numpy().reshape(len(rows), *cache.shape[1:]), mode="clip")
    return value
