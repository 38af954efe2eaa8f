"""Process helpers for tests that kill processes (Linux /proc)."""

from __future__ import annotations

import signal
import time
from pathlib import Path


def default_sigint() -> None:
    """``preexec_fn`` that gives the child the default SIGINT disposition: a test runner started in
    the background by a non-interactive shell (``nohup ... &``) ignores SIGINT, its children inherit
    that, and Python then installs no KeyboardInterrupt handler, so a test's Ctrl-C would be lost."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def alive(pid: int) -> bool:
    """Running (a zombie has exited)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def wait_gone(pids: list[int], timeout_s: float) -> list[int]:
    """The pids still alive after up to ``timeout_s`` seconds."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if alive(p)]
