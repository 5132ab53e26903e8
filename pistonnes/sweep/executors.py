"""Where batches run: one thread per CUDA device; on the CPU, one thread per core.

Warp runs a CPU launch on one thread, so a sweep's chunks are spread over the cores.
Warp calls a CPU kernel through ctypes, which releases the GIL for the call, so threads
of this process keep every core busy: that is the default (``CpuPool``). A pool of
worker processes, one Warp CPU context each, started with ``spawn`` after the parent has
compiled the kernels, is the alternative (``CpuPool(processes=True)``, ``--processes``); measured
on 2 cores it reached 91 % of two single-core runs against 100 % for threads, and each
worker takes about 2 s to start (benchmarks/RESULTS.md). On CUDA one thread per device
launches and waits while the main thread writes results. Every job is one batch of
designs, integrated independently of the others, so results do not depend on which
worker ran them.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
from dataclasses import dataclass

from ..config import Solver
from ..host import follow_parent
from .runner import Batch, BatchResult, Workspace, integrate


@dataclass(frozen=True)
class Job:
    batch: Batch
    solver: Solver
    with_absorber: bool


def _run_on_cpu(job: Job) -> BatchResult:
    return integrate(job.batch, job.solver, job.with_absorber, "cpu")


def warm_kernels(solver: Solver, device: str, with_absorber: bool) -> float:
    """Compile (or load) the sweep's kernels once; returns the seconds it took."""
    import time

    from ..kernels import Tuning, integrator_kernel, wp
    from .runner import REALS

    t0 = time.perf_counter()
    real = REALS[solver.precision][0]
    tuning = Tuning().for_device(wp.get_device(device).is_cuda)
    for absorber in {False, bool(with_absorber)}:
        wp.load_module(integrator_kernel(real, absorber, False, tuning, solver.predictor).module, device=device)
    return time.perf_counter() - t0


class CpuPool:
    """CPU workers: threads of this process (the default), or worker processes with one
    Warp CPU context each."""

    def __init__(self, workers: int, processes: bool = False):
        self.workers = workers
        self.processes = processes
        if processes:
            self._pool = cf.ProcessPoolExecutor(
                max_workers=workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=follow_parent,  # no worker outlives the sweep, however it ends
                initargs=(os.getpid(),),
            )
        else:
            self._pool = cf.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="pistonnes-cpu")

    def submit(self, job: Job) -> cf.Future:
        return self._pool.submit(_run_on_cpu, job)

    def close(self, cancel: bool = False) -> None:
        self._pool.shutdown(wait=not cancel, cancel_futures=cancel)

    @property
    def description(self) -> str:
        kind = "worker process" if self.processes else "thread"
        return f"cpu ({self.workers} {kind}{'es' if self.processes and self.workers > 1 else 's' if self.workers > 1 else ''})"


class InlineCpu:
    """Runs each job at once in this process (one worker: no process to start)."""

    workers = 1
    description = "cpu (1 worker)"

    def submit(self, job: Job) -> cf.Future:
        fut: cf.Future = cf.Future()
        try:
            fut.set_result(_run_on_cpu(job))
        except BaseException as exc:  # delivered through the future, like the pools
            fut.set_exception(exc)
        return fut

    def close(self, cancel: bool = False) -> None:
        pass


class DeviceThreads:
    """One thread per CUDA device, each reusing a workspace sized for the chunk."""

    def __init__(self, devices: list[str], capacity: int, precision: str):
        self.devices = devices
        self.workers = len(devices)
        self._threads = [cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix=d) for d in devices]
        self._workspaces: dict[str, Workspace] = {}
        self._capacity, self._precision = capacity, precision
        self._next = 0

    def _run(self, device: str, job: Job) -> BatchResult:
        ws = self._workspaces.get(device)
        if ws is None or ws.capacity < job.batch.size:
            ws = self._workspaces[device] = Workspace(max(self._capacity, job.batch.size), device, self._precision)
        return integrate(job.batch, job.solver, job.with_absorber, device, workspace=ws)

    def submit(self, job: Job) -> cf.Future:
        k = self._next % len(self.devices)
        self._next += 1
        return self._threads[k].submit(self._run, self.devices[k], job)

    def close(self, cancel: bool = False) -> None:
        for t in self._threads:
            t.shutdown(wait=not cancel, cancel_futures=cancel)

    @property
    def description(self) -> str:
        from .devices import device_description

        return ", ".join(device_description(d) for d in self.devices)
