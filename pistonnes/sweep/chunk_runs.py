"""A sweep's chunks through an executor: a bounded window of jobs in flight, results
handed on in the order submitted, cancellation between chunks, the chunk spans of a
range too large for a list, and the executor's end (behind the maps, or on the way out
of a sweep that stopped)."""

from __future__ import annotations

import collections
import concurrent.futures as cf
import threading
from collections.abc import Callable

from pistonnes.sweep.executors import Executor


def close_behind(runner: Executor) -> cf.Future:
    """``runner.close()`` in a thread of its own; the future of its end."""
    future: cf.Future = cf.Future()

    def close() -> None:
        try:
            runner.close()
        except BaseException as exc:
            future.set_exception(exc)
        else:
            future.set_result(None)

    threading.Thread(target=close, name="pistonnes-close").start()
    return future


def end_executor(runner: Executor, owned: bool, closing: cf.Future | None, cancel: bool) -> None:
    """On the way out of a sweep that stopped: close the executor it owns, or wait for
    the close already under way (its own errors give way to the sweep's)."""
    if not owned:
        return
    if closing is None:
        runner.close(cancel=cancel)
    else:
        cf.wait([closing])


class Cancelled(Exception):
    """The cancel event was seen between chunks (run_sweep raises SweepCancelled)."""


def run_chunks(executor: Executor, jobs, on_done, window: int, cancelled: Callable[[], bool]) -> None:
    """Submit jobs (an iterator of (key, Job)) keeping ``window`` in flight; call
    on_done(key, result) in submission order. Once ``cancelled()``, no job is submitted;
    those not started are dropped, those running finish and are recorded, and Cancelled
    is raised."""
    pending: collections.deque = collections.deque()
    jobs = iter(jobs)
    exhausted = False
    try:
        while True:
            while not exhausted and len(pending) < window and not cancelled():
                try:
                    key, job = next(jobs)
                except StopIteration:
                    exhausted = True
                    break
                pending.append((key, executor.submit(job)))
            if cancelled():
                for _, fut in pending:
                    fut.cancel()
                while pending:
                    key, fut = pending.popleft()
                    if not fut.cancelled():
                        on_done(key, fut.result())
                raise Cancelled
            if not pending:
                return
            key, fut = pending.popleft()
            on_done(key, fut.result())
    finally:
        for _, fut in pending:  # an error (or an interrupt) on the way: drop the rest
            fut.cancel()


def spans(total: int, size: int) -> range:
    """The starts of the chunks of ``size`` over [0, total), lazily (a huge sweep has
    more chunks than a list could hold); chunk k is [k * size, min((k + 1) * size, total))."""
    return range(0, total, size)


def span(start: int, total: int, size: int) -> tuple[int, int]:
    return start, min(start + size, total)
