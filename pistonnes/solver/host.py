"""The machine this process runs on, as far as work division needs to know, and the
worker processes it starts."""

import concurrent.futures as cf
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


def _start_ticks(pid: int) -> int | None:
    """When process ``pid`` started (clock ticks since boot, /proc), or None if it is gone."""
    try:
        stat = open(f"/proc/{pid}/stat").read()
    except OSError:
        return None
    fields = stat[stat.rindex(")") + 2 :].split()
    return None if fields[0] == "Z" else int(fields[19])


def descendants(pid: int) -> list[tuple[int, int]]:
    """(pid, start ticks) of every living process below ``pid`` (Linux's /proc)."""
    parents: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = open(f"/proc/{entry}/stat").read()
            except OSError:
                continue
            parents.setdefault(int(stat[stat.rindex(")") + 2 :].split()[1]), []).append(int(entry))
    found, frontier = [], [pid]
    while frontier:
        frontier = [child for p in frontier for child in parents.get(p, [])]
        found += [(p, t) for p in frontier if (t := _start_ticks(p)) is not None]
    return found


def end_with_this_process(procs: list[tuple[int, int]]):
    """Start a watcher that SIGKILLs ``procs`` ((pid, start ticks), e.g. a local cluster's
    daemons) once this process has ended, however it ends (SIGKILL included); it ends
    then too. Terminate it once they have ended another way. None off Linux."""
    import subprocess

    if not sys.platform.startswith("linux") or not procs:
        return None
    code = "from pistonnes.solver.host import _reap; _reap()"
    targets = [f"{pid}:{start}" for pid, start in procs]
    return subprocess.Popen([sys.executable, "-c", code, str(os.getpid()), *targets], stdin=subprocess.DEVNULL)


def _reap() -> None:
    """The watcher of end_with_this_process (argv: parent pid, then pid:start pairs)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    parent = int(sys.argv[1])
    targets = [tuple(int(x) for x in arg.split(":")) for arg in sys.argv[2:]]
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    for pid, start in targets:
        if _start_ticks(pid) == start:  # the very process, not another given its pid since
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass


def kill_workers(executor: cf.ProcessPoolExecutor) -> None:
    """Cancel what a process pool has queued and kill its workers now, not after the queue."""
    executor.shutdown(wait=False, cancel_futures=True)
    for process in list((getattr(executor, "_processes", None) or {}).values()):
        process.kill()
