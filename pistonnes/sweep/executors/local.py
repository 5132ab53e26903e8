"""``local``: threads of this process, one per CPU core, or one per CUDA device.

Warp runs a CPU launch on one thread and calls a CPU kernel through ctypes, which
releases the GIL for the call, so threads of this process keep every core busy without
the start of a worker process (about 2 s each): on 2 cores threads reached 100 % of two
single-core runs, worker processes 91 % (benchmarks/RESULTS.md). On CUDA one thread per
device launches and waits, reusing a workspace sized for the chunk, while the main thread
writes results.
"""

from __future__ import annotations

import concurrent.futures as cf

from pistonnes.solver.host import available_cores
from pistonnes.sweep.executors import Job


def run_job(job: Job, device: str, tuning, workspace=None):
    """Integrate one job on ``device`` (in whichever thread or process calls it; a CPU
    worker process initialises Warp without its no-CUDA-driver warning: solver.devices)."""
    from pistonnes.solver.devices import init_warp
    from pistonnes.solver.runner import integrate

    if device == "cpu":
        init_warp("cpu")

    return integrate(job.batch, job.solver, job.model, device, workspace=workspace, tuning=tuning)


class LocalExecutor:
    """Threads: ``workers`` (default one per core) for the CPU, one per CUDA device."""

    OPTIONS: tuple[str, ...] = ()

    def __init__(self, *, devices: list[str], workers: int | None, capacity: int, precision: str, tuning):
        self.devices = list(devices)
        self.cuda = self.devices[0].startswith("cuda")
        self.workers = len(self.devices) if self.cuda else (workers or available_cores())
        self._tuning, self._capacity, self._precision = tuning, capacity, precision
        if self.cuda:
            self._threads = [cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix=d) for d in self.devices]
        else:
            self._threads = [cf.ThreadPoolExecutor(max_workers=self.workers, thread_name_prefix="pistonnes-cpu")]
        self._workspaces: dict = {}
        self._next = 0

    def _run_on_device(self, device: str, job: Job):
        from pistonnes.solver.runner import Workspace

        key = (device, job.model.shape)  # the baseline shares the one-pendulum layout
        ws = self._workspaces.get(key)
        if ws is None or ws.capacity < job.batch.size:
            size = max(self._capacity, job.batch.size)
            ws = self._workspaces[key] = Workspace(size, device, self._precision, model=job.model)
        return run_job(job, device, self._tuning, ws)

    def submit(self, job: Job) -> cf.Future:
        if not self.cuda:
            return self._threads[0].submit(run_job, job, "cpu", self._tuning)
        k = self._next % len(self.devices)
        self._next += 1
        return self._threads[k].submit(self._run_on_device, self.devices[k], job)

    def close(self, cancel: bool = False) -> None:
        for pool in self._threads:
            pool.shutdown(wait=not cancel, cancel_futures=cancel)

    @property
    def description(self) -> str:
        from pistonnes.solver.devices import device_description

        if self.cuda:
            return ", ".join(device_description(d) for d in self.devices)
        return f"cpu ({self.workers} thread{'s' if self.workers > 1 else ''})"
