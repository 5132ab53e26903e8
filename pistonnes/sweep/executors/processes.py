"""``processes``: worker processes, one per CPU core (or ``workers``), or one per CUDA
device, each with its own Warp context.

Workers are started with ``spawn`` (never ``fork``: the parent may hold a CUDA context and
Warp's threads) after the parent has compiled the kernels (executors.warm_kernels), so
each loads them from Warp's kernel cache. A worker takes about 2 s to start; on 2 CPU
cores worker processes reached 91 % of two single-core runs against 100 % for threads
(benchmarks/RESULTS.md), so ``local`` stays the default. Jobs and results travel pickled.

Faults: a worker process that dies (SIGKILL, out of memory) breaks its pool, which fails
every chunk it held; the pool is started anew and those chunks run again in it (each at
most JOB_ATTEMPTS times: a chunk may be what kills its worker). ``faults()`` counts the
chunks rerun and the pools broken (``actors_lost``: at least one worker died in each).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
import threading
from concurrent.futures.process import BrokenProcessPool

from pistonnes.solver.host import available_cores, follow_parent
from pistonnes.sweep.executors import Job
from pistonnes.sweep.executors.local import run_job

JOB_ATTEMPTS = 3  # a chunk whose worker died this many times fails (it may be the cause)

# a CUDA worker's workspace, kept from one job to the next (one per worker process)
_WORKSPACE: dict = {}


def _run_in_worker(job: Job, device: str, tuning, capacity: int, precision: str):
    if device == "cpu":
        return run_job(job, device, tuning)
    from pistonnes.solver.runner import Workspace

    key = (device, job.model.shape)  # the baseline shares the one-pendulum layout
    ws = _WORKSPACE.get(key)
    if ws is None or ws.capacity < job.batch.size or ws.precision != precision:
        ws = _WORKSPACE[key] = Workspace(max(capacity, job.batch.size), device, precision, model=job.model)
    return run_job(job, device, tuning, ws)


class ProcessExecutor:
    """Spawned worker processes: ``workers`` (default one per core) for the CPU, one per
    CUDA device."""

    OPTIONS: tuple[str, ...] = ()

    def __init__(self, *, devices: list[str], workers: int | None, capacity: int, precision: str, tuning):
        self.devices = list(devices)
        self.cuda = self.devices[0].startswith("cuda")
        self.workers = len(self.devices) if self.cuda else (workers or available_cores())
        self._args = (tuning, capacity, precision)
        context = multiprocessing.get_context("spawn")
        # no worker outlives the sweep, however it ends (host.follow_parent)
        self._spawn = dict(mp_context=context, initializer=follow_parent, initargs=(os.getpid(),))
        self._pools = [self._new_pool() for _ in (self.devices if self.cuda else [None])]
        self._broken: list = []  # pools a dead worker broke, shut down on close
        self._lock = threading.Lock()
        self._next = 0
        self.reruns = 0  # chunks sent again after their worker died
        self.pools_broken = 0  # pools started anew after a worker died
        self._closing = False

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=1 if self.cuda else self.workers, **self._spawn)

    def submit(self, job: Job) -> cf.Future:
        k = self._next % len(self._pools)
        self._next += 1
        outer = _Rerunnable()
        self._send(k, job, outer, 0)
        return outer

    def _send(self, k: int, job: Job, outer: _Rerunnable, attempts: int) -> None:
        device = self.devices[k] if self.cuda else "cpu"
        with self._lock:
            pool = self._pools[k]
            try:
                inner = pool.submit(_run_in_worker, job, device, *self._args)
            except BrokenProcessPool:  # broken before its chunks said so: started anew here
                self._replace(k, pool)
                pool = self._pools[k]
                inner = pool.submit(_run_in_worker, job, device, *self._args)
            outer.inner = inner
        inner.add_done_callback(lambda f: self._landed(k, job, outer, attempts, pool, f))

    def _landed(self, k: int, job: Job, outer: _Rerunnable, attempts: int, pool, inner: cf.Future) -> None:
        """A chunk's worker answered: its result, its error, or, where the worker died,
        the chunk sent again to a pool started anew."""
        if inner.cancelled():
            cf.Future.cancel(outer)
            return
        exc = inner.exception()
        if isinstance(exc, BrokenProcessPool) and attempts + 1 < JOB_ATTEMPTS and not self._closing:
            with self._lock:
                self._replace(k, pool)
                self.reruns += 1
            self._send(k, job, outer, attempts + 1)
        elif outer.cancelled():
            return
        elif exc is not None:
            outer.set_exception(exc)
        else:
            outer.set_result(inner.result())

    def _replace(self, k: int, pool) -> None:
        """Pool ``k`` found broken: the first to find it starts another (lock held)."""
        if self._pools[k] is pool:
            self._broken.append(pool)
            self._pools[k] = self._new_pool()
            self.pools_broken += 1

    def faults(self) -> dict:
        """Chunks rerun and pools broken by a dead worker (executors.executor_faults)."""
        with self._lock:
            lost = [f"a worker process of pool {i + 1} (the pool started anew)" for i in range(self.pools_broken)]
            return {"reruns": self.reruns, "actors_lost": self.pools_broken, "lost_actors": lost}

    def worker_pids(self) -> list[int]:
        """The worker processes running now (tests kill one)."""
        with self._lock:
            return [pid for pool in self._pools for pid in (getattr(pool, "_processes", None) or {})]

    def close(self, cancel: bool = False) -> None:
        self._closing = True
        with self._lock:
            pools = list(self._pools)
        for pool in pools:
            pool.shutdown(wait=not cancel, cancel_futures=cancel)
        for pool in self._broken:
            pool.shutdown(wait=False)

    @property
    def description(self) -> str:
        if self.cuda:
            from pistonnes.solver.devices import device_description

            return ", ".join(device_description(d) + " (worker process)" for d in self.devices)
        return f"cpu ({self.workers} worker process{'es' if self.workers > 1 else ''})"


class _Rerunnable(cf.Future):
    """The future a sweep holds of a chunk that may run again: cancelled only while the
    worker's own future (``inner``, its last attempt's) may still be cancelled."""

    inner: cf.Future | None = None

    def cancel(self) -> bool:
        inner = self.inner
        if inner is not None and not inner.cancel():
            return False
        return super().cancel()
