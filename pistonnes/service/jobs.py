"""Jobs: what a submission is checked for, and the worker that runs the queue.

A submission is TOML text and the name of the file it came from. It is checked as the
command line checks a config (the same one-line ``ConfigError``, ``FILE:LINE:`` where the
key is written) and its designs are counted against the server's ``--max-designs``;
nothing is stored unless it passes. Trace files are the server's: a config may name one
only inside the folder ``pistonnes serve --traces DIR`` gives, and its contents are read
when the job runs (the file may change while the job waits), so a bad trace fails the job
with the line the command line would print.

The :class:`Worker` runs the queued jobs one at a time, first in first out, in one thread
of the server process, each as ``pistonnes.run_sweep(config, DIR/jobs/<id>, resume=True,
progress=..., cancel=...)``. The Warp modules that the first job compiles (or loads from
the kernel cache) stay loaded in the process, so a later job's compile time is near zero
(its ``timings.compile_s`` shows it). Cancelling sets the job's ``threading.Event``:
``SweepCancelled`` ends it ``cancelled``. A server that stops (or dies) leaves its job's
folder resumable; the job goes back to the queue and continues from its manifest.
"""

from __future__ import annotations

import os
import secrets
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from pistonnes.errors import ConfigError, PistonnesError, ServiceError, SweepCancelled, WorkersLost
from pistonnes.service.store import Store

DEFAULT_MAX_DESIGNS = 20_000_000  # the library's default [sweep] limit
JOB_NICE = 10  # the job threads' nice value above the server's (_lower_priority)
MAX_CONFIG_BYTES = 1 << 20  # a TOML config is a few kB; this bounds what a request can send
STOP_WAIT_S = 2.0  # how long a stopping server waits for its job's chunks in flight [s]


@dataclass(frozen=True)
class Submission:
    """A checked submission: the TOML text, its file name, and the designs it sweeps."""

    text: str
    name: str
    designs_total: int


def new_job_id() -> str:
    return secrets.token_hex(8)


def job_folder(root: Path, job_id: str) -> Path:
    return Path(root) / "jobs" / job_id


def _located(exc: ConfigError, text: str, name: str) -> ConfigError:
    from pistonnes.io.config import located

    return located(exc, text, name) if exc.key else exc


def load_job_config(text: str, name: str, base_dir: Path):
    """The Config of a job's TOML text (errors as the command line words them)."""
    from pistonnes.io.config import load_config_text

    return load_config_text(text, where=name, base_dir=base_dir, source="")


def check_traces(cfg, text: str, name: str, traces: Path | None) -> None:
    """A trace a config names must be a file inside the server's trace folder."""
    for section in ("pressure", "speed"):
        part = getattr(cfg, section)
        if part.model != "trace":
            continue
        key = f"{section}.trace"
        shown = f"[{section}] trace = {part.trace!r}"
        if traces is None:
            raise _located(
                ConfigError(
                    f"{shown}: this server reads no trace files; expected a config without traces, or a server started with --traces DIR",
                    key=key,
                ),
                text,
                name,
            )
        path = (traces / part.trace).resolve()
        if Path(part.trace).is_absolute() or not path.is_relative_to(traces.resolve()):
            raise _located(
                ConfigError(f"{shown}: outside the server's trace folder; expected a path inside it", key=key),
                text,
                name,
            )


def check_submission(body: bytes, name: str, max_designs: int, traces: Path | None) -> Submission:
    """Check a submitted config; raises ConfigError (the command line's line) or a
    ServiceError with status 413 (too large) before anything is stored."""
    from pistonnes.sweep.grid import parse_sweep

    if len(body) > MAX_CONFIG_BYTES:
        raise ServiceError(
            f"the config is {len(body):,} bytes; expected at most {MAX_CONFIG_BYTES:,} (a TOML config)", 413
        )
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{name}: the config is not UTF-8 text (byte {exc.start}); expected a TOML file") from None
    cfg = load_job_config(text, name, traces or Path("."))
    check_traces(cfg, text, name, traces)
    try:
        size = parse_sweep(cfg).size
    except ConfigError as exc:
        raise _located(exc, text, name) from None
    if size > max_designs:
        raise ServiceError(
            f"{name}: the sweep has {size:,} designs; this server takes at most {max_designs:,} a job (pistonnes serve --max-designs): expected a smaller sweep",
            413,
        )
    return Submission(text, name, int(size))


class Worker:
    """Runs the queue's jobs one at a time, first in first out, in a thread of its own.

    ``executor``/``executor_options`` go to run_sweep as they are ('local', or 'ray' with
    {'address': ...}); ``traces`` is the folder configs' relative trace paths are read
    from; ``run_sweep`` is pistonnes.run_sweep (tests may give another)."""

    def __init__(
        self,
        store: Store,
        root: Path,
        executor: str = "local",
        executor_options: dict | None = None,
        traces: Path | None = None,
        run_sweep=None,
        poll_s: float = 1.0,
    ):
        self.store, self.root = store, Path(root)
        self.executor, self.executor_options = executor, dict(executor_options or {})
        self.traces = traces
        self._run_sweep = run_sweep
        self.poll_s = poll_s
        self._wake = threading.Event()
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._current: tuple[str, threading.Event] | None = None
        self._rate = (0.0, 0, 0)  # (start [s], designs done then, designs done now) of the running job
        self._thread: threading.Thread | None = None
        self.stop_by = float("inf")  # when a stop stops waiting for the job (time.monotonic)

    # ------------------------------------------------------------- control
    def start(self) -> None:
        self.store.recover()
        self._thread = threading.Thread(target=self._loop, name="pistonnes-jobs", daemon=True)
        self._thread.start()

    def wake(self) -> None:
        """A job was queued."""
        self._wake.set()

    def cancel(self, job_id: str) -> None:
        """Stop the job ``job_id`` between chunks, if it is the one running."""
        with self._lock:
            if self._current and self._current[0] == job_id:
                self._current[1].set()

    def begin_stop(self, wait_s: float = STOP_WAIT_S) -> None:
        """Stop taking jobs, and ask the running one to stop now (it stops as the chunks
        in flight end, each recorded in its manifest); it has ``wait_s`` [s] from the
        first call to do so (``stop_by``). Returns at once."""
        if not self._stopping.is_set():
            self.stop_by = time.monotonic() + wait_s
        self._stopping.set()
        self._wake.set()
        with self._lock:
            if self._current:
                self._current[1].set()

    @property
    def stopping(self) -> bool:
        """A stop was asked for (the server is shutting down)."""
        return self._stopping.is_set()

    @property
    def stopped(self) -> bool:
        """No job thread runs (never started, or ended)."""
        return self._thread is None or not self._thread.is_alive()

    def stop(self, wait_s: float = STOP_WAIT_S) -> None:
        """Stop taking jobs; the running one stops between chunks and goes back to the
        queue (it resumes at the next start). Waits for it until ``stop_by`` (``wait_s``
        [s] after the first begin_stop); a job still in a chunk then is put back in the
        queue all the same (its manifest has the chunks done; those in flight run again
        at the next start)."""
        self.begin_stop(wait_s)
        if self._thread is not None:
            self._thread.join(max(0.0, self.stop_by - time.monotonic()))
        if not self.stopped:
            self._leave_running_job()

    def _leave_running_job(self) -> None:
        with self._lock:
            job_id = self._current[0] if self._current else None
        if job_id is None:
            return
        job = self.store.job(job_id)
        if job is None:
            return
        if job.cancel_requested:
            self.store.finish(job_id, "cancelled")
        else:
            self.store.requeue(job_id, job.attempts)

    @property
    def designs_per_s(self) -> float:
        """This attempt's rate of the running job [designs/s] (0 when idle)."""
        with self._lock:
            if self._current is None:
                return 0.0
            t0, d0, d = self._rate
        elapsed = time.monotonic() - t0
        return (d - d0) / elapsed if elapsed > 0 and d > d0 else 0.0

    # ----------------------------------------------------------------- loop
    def _loop(self) -> None:
        _lower_priority()
        while not self._stopping.is_set():
            job = self.store.take_next()
            if job is None:
                self._wake.wait(self.poll_s)
                self._wake.clear()
                continue
            try:
                self._run(job)
            except Exception:  # the store failed: say so, keep the server serving
                traceback.print_exc(file=sys.stderr)
                time.sleep(self.poll_s)

    def _run(self, job) -> None:
        cancel = threading.Event()
        with self._lock:
            self._current = (job.id, cancel)
            self._rate = (time.monotonic(), job.designs_done, job.designs_done)
        if job.cancel_requested or self._stopping.is_set():
            cancel.set()
        t0 = time.perf_counter()
        queued_s = self._first_wait(job)
        try:
            result = self._sweep(job, cancel)
        except SweepCancelled:
            if self._stopping.is_set() and not self.store.job(job.id).cancel_requested:
                self.store.requeue(job.id, job.attempts)
            else:
                self.store.finish(job.id, "cancelled", timings={"queued_s": queued_s, "wall_s": _since(t0)})
        except PistonnesError as exc:
            self.store.finish(
                job.id,
                "failed",
                error=self._shown(self._message(exc, job)),
                timings={"queued_s": queued_s, "wall_s": _since(t0)},
            )
        except Exception as exc:  # a bug or an unexpected failure: the job fails, the server goes on
            traceback.print_exc(file=sys.stderr)
            self.store.finish(
                job.id,
                "failed",
                error=f"internal error: {type(exc).__name__}: {exc}",
                timings={"queued_s": queued_s, "wall_s": _since(t0)},
            )
        else:
            self.store.record_resumed(job.id, result.chunks_skipped)
            timings = {
                "queued_s": queued_s,
                "compile_s": result.compile_s,
                "kernels_s": result.integrate_s,
                "writing_s": result.write_s,
                "maps_s": result.plots_s,
                "wall_s": result.wall_s,
            }
            self.store.finish(
                job.id, "succeeded", timings=timings, status_counts=result.status_counts, faults=result.faults
            )
        finally:
            with self._lock:
                self._current = None

    def _first_wait(self, job) -> float:
        """Seconds from the job's submission to its first start (later attempts' waits
        are in their own rows: Store.attempts)."""
        attempts = self.store.attempts(job.id)
        return attempts[0].queued_s if attempts else (job.started_at or time.time()) - job.created_at

    @staticmethod
    def _message(exc: PistonnesError, job) -> str:
        """A failed job's error in the service's words: a config error at its line, and
        a lost cluster with what a client can do (the service does not resume a failed
        job: its folder's chunks stay there until it is deleted)."""
        if isinstance(exc, ConfigError):
            return str(_located(exc, job.config, job.name))
        if isinstance(exc, WorkersLost):
            return f"executor {exc.executor!r}: {exc.reason}; the job failed: expected live workers, then the config submitted again (a new job, from the start)"
        return str(exc)

    def _shown(self, message: str) -> str:
        """A message as a client sees it: the server's own folders (traces, root) left
        out of the paths it names."""
        for folder in (self.traces, self.root.resolve(), self.root):
            if folder is not None:
                message = message.replace(str(folder) + os.sep, "")
        return message

    def _sweep(self, job, cancel: threading.Event):
        run_sweep = self._run_sweep
        if run_sweep is None:
            from pistonnes.sweep.scan import run_sweep

            _import_job_modules()

        folder = job_folder(self.root, job.id)
        cfg = load_job_config(job.config, job.name, self.traces or folder)

        def progress(p):
            self.store.record_progress(job.id, p)
            with self._lock:
                self._rate = (*self._rate[:2], p.designs_done)

        return run_sweep(
            cfg,
            folder,
            executor=self.executor,
            executor_options=self.executor_options,
            resume=True,  # an empty folder starts afresh; one a dead server left, continues
            progress=progress,
            cancel=cancel,
            draw_plots=_draw_maps,
        )


def _lower_priority() -> None:
    """Give the job thread, and the threads its sweeps start (Linux threads inherit
    their creator's nice value), a lower CPU priority than the server's: requests are
    answered first and sweeps take the CPU left (the status latency under load,
    benchmarks/RESULTS.md). Best effort: where the OS does not allow it, nothing changes."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, min(19, os.getpriority(os.PRIO_PROCESS, tid) + JOB_NICE))
    except (AttributeError, OSError):
        pass


def _import_job_modules() -> None:
    """Import what a job needs (Warp, pandas, matplotlib) when the first one starts:
    an import holds the interpreter for a second or two, which the first job's start
    pays once rather than a request arriving while its maps begin."""
    import matplotlib.figure  # noqa: F401

    from pistonnes.plots import sweep  # noqa: F401
    from pistonnes.sweep import scan  # noqa: F401


def _draw_maps(folder: Path) -> None:
    """The maps, drawn in this process: the job thread is the only one drawing, and a
    server that spawned drawing workers would have more processes to end with it."""
    from pistonnes.plots.sweep import draw_from_folder

    draw_from_folder(folder, workers=1)


def _since(t0: float) -> float:
    return time.perf_counter() - t0
