"""No worker outlives the sweep: local workers and their forkserver watch their parent.

- The forkserver imports this module first (``set_forkserver_preload``); when the sweep
  process that started it is its parent (:data:`ENV` says which), it asks Linux to kill it
  when that parent dies (``prctl(PR_SET_PDEATHSIG)``).
- Each worker, started by the forkserver, runs :func:`watch_parent` as its pool initializer:
  the same ``prctl`` on its own parent, and a thread that exits the worker as soon as its
  parent changes (``os.getppid()``: the portable fallback where ``prctl`` does not exist).

So SIGKILL of the sweep (no handler can run) takes the forkserver down at once and each
worker within :data:`POLL_S` seconds; SIGTERM and SIGINT additionally stop the workers from
the parent (:class:`codesign.sweep.executors.ProcessExecutor`).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time

__all__ = ["ENV", "POLL_S", "die_with_parent", "watch_parent"]

ENV = "CODESIGN_SWEEP_PARENT"  # the pid of the sweep process that starts the forkserver
POLL_S = 0.2
PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux only).

    Parameters
    ----------
    sig : int
        The signal, SIGKILL by default (no handler can delay it).

    Returns
    -------
    bool
        Whether the request was accepted.
    """
    if not sys.platform.startswith("linux"):
        return False
    with contextlib.suppress(OSError, AttributeError):
        return ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    return False


def watch_parent(expected_parent: int | None = None) -> None:
    """Pool initializer: leave when the parent does.

    Parameters
    ----------
    expected_parent : int or None
        The parent's pid; ``None``: the parent at the time of the call.
    """
    parent = os.getppid() if expected_parent is None else expected_parent
    die_with_parent()
    if os.getppid() != parent:  # the parent died before prctl was in place
        os._exit(1)

    def poll() -> None:
        while os.getppid() == parent:
            time.sleep(POLL_S)
        os._exit(1)

    threading.Thread(target=poll, name="codesign-watch-parent", daemon=True).start()


if os.environ.get(ENV) == str(os.getppid()):  # imported by the sweep's forkserver
    die_with_parent()
