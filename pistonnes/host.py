"""The machine this process runs on, as far as work division needs to know, and the
worker processes it starts."""

import ctypes
import os
import signal
import sys
import threading
import time


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


PR_SET_PDEATHSIG = 1  # linux/prctl.h
PARENT_POLL_S = 0.5


def follow_parent(parent_pid: int) -> None:
    """Initializer of a worker process: end it as soon as ``parent_pid``, the process
    that started it, ends, however that ends (SIGKILL included), so that no worker
    outlives its command.

    On Linux the kernel sends SIGKILL on the parent's death (``PR_SET_PDEATHSIG``);
    everywhere a daemon thread also watches the parent id, which changes when the
    worker is re-parented, and exits. Ctrl-C is left to the parent, which ends its
    workers itself, instead of every worker printing its own traceback.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before the line above
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="pistonnes-follow-parent", daemon=True).start()


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)
