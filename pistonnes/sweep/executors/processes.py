"""``processes``: worker processes, one per CPU core (or ``workers``), or one per CUDA
device, each with its own Warp context.

Workers are started with ``spawn`` (never ``fork``: the parent may hold a CUDA context and
Warp's threads) after the parent has compiled the kernels (executors.warm_kernels), so
each loads them from Warp's kernel cache. A worker takes about 2 s to start; on 2 CPU
cores worker processes reached 91 % of two single-core runs against 100 % for threads
(benchmarks/RESULTS.md), so ``local`` stays the default. Jobs and results travel pickled.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os

from pistonnes.solver.host import available_cores, follow_parent
from pistonnes.sweep.executors import Job
from pistonnes.sweep.executors.local import run_job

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
        spawn = dict(mp_context=context, initializer=follow_parent, initargs=(os.getpid(),))
        if self.cuda:
            self._pools = [cf.ProcessPoolExecutor(max_workers=1, **spawn) for _ in self.devices]
        else:
            self._pools = [cf.ProcessPoolExecutor(max_workers=self.workers, **spawn)]
        self._next = 0

    def submit(self, job: Job) -> cf.Future:
        k = self._next % len(self._pools)
        self._next += 1
        device = self.devices[k] if self.cuda else "cpu"
        return self._pools[k].submit(_run_in_worker, job, device, *self._args)

    def close(self, cancel: bool = False) -> None:
        for pool in self._pools:
            pool.shutdown(wait=not cancel, cancel_futures=cancel)

    @property
    def description(self) -> str:
        if self.cuda:
            from pistonnes.solver.devices import device_description

            return ", ".join(device_description(d) + " (worker process)" for d in self.devices)
        return f"cpu ({self.workers} worker process{'es' if self.workers > 1 else ''})"
