"""Drawing workers started ahead of the maps: a sweep's figures are drawn in spawned
processes (plots.sweep), and a spawned worker takes about 1.5 s to start (it imports
matplotlib, pandas and pyarrow, and loads its fonts); started when the sweep begins,
the workers start while the kernels run and are ready when the dataset is complete.

Light on purpose (no matplotlib here): the sweep's process creates the pool between
chunks, and only the workers import the drawing modules, in their initializer. Spawn,
not fork: the sweep's process may hold a CUDA context and Warp's threads. Each worker
ends with its parent, however the parent ends (host.follow_parent), ignores Ctrl-C
(the parent ends its workers), and ``close`` ends them at once.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os

from pistonnes.solver.host import available_cores, follow_parent, kill_workers


def drawing_workers(n_figures: int) -> int:
    """Workers worth starting ahead for ``n_figures`` figures: one a figure, at most one
    a core; none for fewer than two figures (one is drawn in the sweep's process)."""
    return min(n_figures, available_cores()) if n_figures >= 2 else 0


class DrawingPool:
    """``workers`` spawned drawing processes, started now (each runs its initializer,
    which imports the drawing modules and draws a small figure once)."""

    def __init__(self, workers: int):
        self.workers = workers
        self.executor = cf.ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start_worker,
            initargs=(os.getpid(),),
        )
        for _ in range(workers):  # a pool spawns a worker a submitted call: start them all now
            self.executor.submit(_ready)

    def map(self, function, items):
        return self.executor.map(function, items)

    def close(self, kill: bool = False) -> None:
        """End the workers: at once (``kill``, after an error or Ctrl-C), else once idle."""
        if kill:
            kill_workers(self.executor)
        self.executor.shutdown(wait=True, cancel_futures=True)

    def end_now(self) -> None:
        """End the workers before this process ends at once (os._exit, a second signal):
        kill them, then release the pool's named semaphores as a normal exit would, so
        that multiprocessing's resource tracker has no leak to report after the
        command's last line."""
        from multiprocessing import util

        kill_workers(self.executor)
        util._run_finalizers(0)  # what interpreter exit runs: SemLock cleanup (unlink, unregister)


def _ready() -> None:
    """A call that only makes the pool start a worker."""


def _start_worker(parent_pid: int) -> None:
    """A drawing worker's start: follow the parent, then import the drawing modules and
    draw a small figure (fonts, text layout, the PNG encoder), so that the first map it
    is given is drawn at the speed of the next."""
    follow_parent(parent_pid)
    import io

    from matplotlib.figure import Figure

    from pistonnes.plots import sweep  # noqa: F401 - the drawing modules, imported once here

    fig = Figure(figsize=(2, 1.5), dpi=50, layout="constrained")
    ax = fig.subplots()
    ax.set_title("ΔV [%]")
    ax.imshow([[0.0, 1.0]])
    fig.savefig(io.BytesIO(), format="png")
