"""Processes as /proc shows them (Linux), for tests that check that none is left behind.

A process is named by (pid, start time in clock ticks since boot), so a pid the kernel
reuses is not taken for the process that had it. A zombie (state Z: ended, not yet
reaped by its parent) counts as ended.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

PROC = Path("/proc")


@dataclass(frozen=True)
class Proc:
    pid: int
    ppid: int
    pgid: int
    start: int
    state: str
    cmdline: str


def read(pid: int) -> Proc | None:
    """The process ``pid``, or None if there is none (or /proc cannot tell)."""
    try:
        stat = (PROC / str(pid) / "stat").read_text()
        raw = (PROC / str(pid) / "cmdline").read_bytes()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    fields = stat[stat.rindex(")") + 2 :].split()
    cmd = raw.replace(b"\0", b" ").decode(errors="replace").strip()
    return Proc(pid, int(fields[1]), int(fields[2]), int(fields[19]), fields[0], cmd)


def every() -> list[Proc]:
    out = []
    for entry in PROC.iterdir():
        if entry.name.isdigit():
            p = read(int(entry.name))
            if p is not None:
                out.append(p)
    return out


def alive(p: Proc) -> bool:
    """Whether the very process ``p`` (same pid, same start) is still running."""
    now = read(p.pid)
    return now is not None and now.start == p.start and now.state != "Z"


def descendants(pid: int) -> list[Proc]:
    """Every living process below ``pid`` (children, theirs, ...)."""
    table = [p for p in every() if p.state != "Z"]
    found, frontier = [], {pid}
    while frontier:
        level = [p for p in table if p.ppid in frontier]
        found += level
        frontier = {p.pid for p in level}
    return found


def ours(pid: int | None = None) -> set[Proc]:
    """Living processes that belong to ``pid`` (default: this one): its children and
    every process in its process group, which orphans keep when re-parented."""
    pid = pid or os.getpid()
    group = os.getpgid(pid)
    return {p for p in every() if p.pid != pid and p.state != "Z" and (p.ppid == pid or p.pgid == group)}


# multiprocessing's resource tracker: one per process that used a process pool, it reads
# a pipe from that process and ends when the process does (so it cannot outlive it)
RESOURCE_TRACKER = "from multiprocessing.resource_tracker import main"


def left_behind(before: set[Proc], timeout_s: float = 10.0, pid: int | None = None) -> list[Proc]:
    """Processes of ours that were not there ``before`` and are still alive after up to
    ``timeout_s`` seconds (a process that is ending is given that long); the resource
    tracker of the process ``pid`` (default: this one) does not count, since it ends with
    that process."""
    deadline = time.monotonic() + timeout_s
    parent = os.getpid() if pid is None else pid
    while True:
        new = [
            p
            for p in ours(pid)
            if (p.pid, p.start) not in {(b.pid, b.start) for b in before}
            and alive(p)
            and not (RESOURCE_TRACKER in p.cmdline and p.ppid == parent)
        ]
        if not new or time.monotonic() > deadline:
            return new
        time.sleep(0.1)


def wait_gone(procs, timeout_s: float) -> list[Proc]:
    """Those of ``procs`` still alive after up to ``timeout_s`` seconds."""
    deadline = time.monotonic() + timeout_s
    while True:
        living = [p for p in procs if alive(p)]
        if not living or time.monotonic() > deadline:
            return living
        time.sleep(0.05)
