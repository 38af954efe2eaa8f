"""Worker processes: they die with their parent, and asking for more of them than there are cores
is logged.

:func:`die_with_parent` is for the first line of a worker (a pool's ``initializer``): a parent
killed by SIGKILL runs no cleanup, and a worker blocked on its task queue would otherwise wait
forever (it holds that queue's write end itself, so it never sees end-of-file). Collection workers
(:mod:`upp.collect.collect`) use it; evaluation's vector-env workers can (gymnasium's
``AsyncVectorEnv`` workers see their pipe close when the parent dies, and exit after the step they
are in).

:func:`warn_oversubscription` is called where a worker count is chosen (collection ``workers``,
evaluation ``n_envs``).
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import sys
import threading
import time
from pathlib import Path

log = logging.getLogger(__name__)

ORPHAN_EXIT_CODE = 75
"""The exit status of a worker that found its parent gone."""
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def die_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """Make this process exit as soon as its parent ``parent_pid`` does, however it dies.

    ``parent_pid`` is the parent's ``os.getpid()``, taken in the parent (pass it to the worker):
    a worker that starts after its parent died (it was re-parented) exits at once. Then, on Linux,
    the kernel is asked to SIGKILL this process when its parent exits (``PR_SET_PDEATHSIG``); the
    kernel sends it when the parent *thread* that started this process ends, so it is set only if
    that thread is the parent's main thread (read from ``/proc``), which lives as long as the
    process. Everywhere, a daemon thread also checks ``os.getppid()`` every ``poll_s`` seconds
    (it needs the GIL, so a worker busy in C code that holds it exits when that call returns).
    """
    if os.getppid() != parent_pid:
        os._exit(ORPHAN_EXIT_CODE)
    if sys.platform.startswith("linux") and _started_by_main_thread(parent_pid):
        _set_parent_death_signal(signal.SIGKILL)
        if os.getppid() != parent_pid:  # died between the check above and the prctl
            os._exit(ORPHAN_EXIT_CODE)
    threading.Thread(
        target=_watch_parent, args=(parent_pid, poll_s), name="die-with-parent", daemon=True
    ).start()


def _started_by_main_thread(parent_pid: int) -> bool:
    """Whether this process is a child of ``parent_pid``'s main thread (False when unknown)."""
    try:
        children = Path(f"/proc/{parent_pid}/task/{parent_pid}/children").read_text().split()
    except OSError:
        return False
    return str(os.getpid()) in children


def _set_parent_death_signal(sig: int) -> bool:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int, poll_s: float) -> None:
    while os.getppid() == parent_pid:
        time.sleep(poll_s)
    os._exit(ORPHAN_EXIT_CODE)


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def warn_oversubscription(setting: str, value: int, extra: int = 0, cores: int | None = None) -> bool:
    """Log a warning when ``setting=value`` runs more busy processes than there are cores.

    ``value`` workers plus ``extra`` busy processes besides them (e.g. the policy process that
    drives evaluation's env workers). Returns whether it warned.
    """
    cores = available_cores() if cores is None else int(cores)
    busy = int(value) + int(extra)
    if busy <= cores:
        return False
    best = max(1, cores - int(extra))
    log.warning(
        "%s=%d runs %d busy processes on %d cores: they take turns on the cores, each at about "
        "1/%.1f of its speed, so this is no faster than %s=%d and usually slower (2.6x slower was "
        "measured for evaluation with n_envs above the cores); set %s <= %d",
        setting,
        value,
        busy,
        cores,
        busy / cores,
        setting,
        best,
        setting,
        best,
    )
    return True
