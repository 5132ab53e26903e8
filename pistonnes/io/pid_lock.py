"""An exclusive, non-blocking lock on a file that names its holder (``pid N``): the
results folder of a sweep (io.dataset) and the root of a sweep service (service.app)
each allow one process at a time. The lock is the kernel's (flock), so it ends with the
process that holds it, however that ends."""

from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path


class LockHeld(Exception):
    """Another process holds the lock; ``holder`` is what it wrote there (``pid N``)."""

    def __init__(self, holder: str):
        super().__init__(holder)
        self.holder = holder


def acquire(path: Path) -> int:
    """Take the lock on ``path`` (created, its folder too) and write this process's id
    into it; returns its descriptor, for release. LockHeld if another process has it;
    another OSError as it comes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "another process"
        os.close(fd)
        if exc.errno in (errno.EAGAIN, errno.EACCES):
            raise LockHeld(holder) from None
        raise
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()}".encode(), 0)
    return fd


def release(fd: int) -> None:
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)
