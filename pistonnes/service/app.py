"""The FastAPI app of ``pistonnes serve`` and the function that serves it under uvicorn.

State lives under one folder ``root`` (default ``results/service``): ``service.db``
(SQLite, WAL: jobs and tokens, pistonnes.service.store), ``jobs/<id>/`` (each job's
results, the layout of ``pistonnes sweep``), ``cache/<id>/`` (the one-file Parquet
export, made on first download) and ``server.lock`` (held while a server runs, so two
servers never share a queue; the kernel drops it when the process dies).

Importing this module loads neither Warp nor matplotlib: the job thread imports them
when the first job runs, so the server starts in about a second.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import uvicorn
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from pistonnes import __version__
from pistonnes.errors import ConfigError, OutputError, PistonnesError, QueryError, ServiceError
from pistonnes.io import pid_lock
from pistonnes.service.jobs import DEFAULT_MAX_DESIGNS, Worker
from pistonnes.service.loopback import listens_on_loopback
from pistonnes.service.routes import ROUTES, service_error_status, validation_detail
from pistonnes.service.store import Store

DEFAULT_ROOT = Path("results") / "service"
LOCK = "server.lock"


@dataclass
class Service:
    """What the handlers share: the store, the job worker and the server's settings."""

    store: Store
    worker: Worker
    root: Path
    max_designs: int
    traces: Path | None

    @property
    def cache(self) -> Path:
        return self.root / "cache"


def create_app(
    root: str | Path = DEFAULT_ROOT,
    *,
    executor: str = "local",
    executor_options: dict | None = None,
    max_designs: int = DEFAULT_MAX_DESIGNS,
    traces: str | Path | None = None,
    run_sweep=None,
) -> FastAPI:
    """The app over the state in ``root``; its job worker starts and stops with it."""
    root = Path(root)
    store = Store(root)
    traces = Path(traces).resolve() if traces else None
    worker = Worker(store, root, executor, executor_options, traces=traces, run_sweep=run_sweep)
    service = Service(store, worker, root, max_designs, traces)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        worker.start()
        try:
            yield
        finally:
            worker.stop()

    app = FastAPI(title="pistonnes", version=__version__, lifespan=lifespan, docs_url="/api/docs", redoc_url=None)
    app.state.service = service
    for route in ROUTES:
        app.add_api_route(route.path, route.handler, methods=[route.method], summary=route.summary)

    @app.exception_handler(ConfigError)
    @app.exception_handler(QueryError)
    async def unprocessable(request: Request, exc: PistonnesError):
        return JSONResponse({"detail": str(exc)}, status_code=422)

    @app.exception_handler(ServiceError)
    async def refused(request: Request, exc: ServiceError):
        return JSONResponse({"detail": str(exc)}, status_code=service_error_status(exc))

    @app.exception_handler(OutputError)
    async def unreadable(request: Request, exc: OutputError):
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError):
        return JSONResponse({"detail": validation_detail(exc.errors())}, status_code=422)

    return app


@contextlib.contextmanager
def server_lock(root: Path):
    """Hold ``root/server.lock`` while a server runs (ServiceError if another holds it)."""
    try:
        fd = pid_lock.acquire(root / LOCK)
    except pid_lock.LockHeld as held:
        raise ServiceError(
            f"--root {str(root)!r} is in use by a running pistonnes serve ({held.holder}); expected a root no other server uses"
        ) from None
    try:
        yield
    finally:
        pid_lock.release(fd)


GRACEFUL_S = 1  # what uvicorn gives open requests (event streams) once it stops listening [s]


class _Server(uvicorn.Server):
    """uvicorn's server, whose first SIGINT or SIGTERM asks the job worker to stop at once
    and keeps serving (the listening socket answers) until the job is back in the queue
    or the worker's time is up (Worker.stop_by); only then does uvicorn's own shutdown
    begin. A second signal is uvicorn's: the wait for the job ends there."""

    def __init__(self, config: uvicorn.Config, worker: Worker):
        super().__init__(config)
        self.worker = worker
        self.stopping = False

    def handle_exit(self, sig, frame) -> None:
        if self.stopping or not self.started:
            super().handle_exit(sig, frame)
            return
        self._captured_signals.append(sig)  # raised again once shut down: the exit status says which
        self.stopping = True
        self.worker.begin_stop()

    async def on_tick(self, counter: int) -> bool:
        if self.stopping and (self.worker.stopped or time.monotonic() >= self.worker.stop_by):
            self.should_exit = True
        return await super().on_tick(counter)


def serve(root: Path, host: str, port: int, **options) -> None:
    """Run the app under uvicorn until SIGINT or SIGTERM: the running job is then asked to
    stop at once and goes back to the queue, its chunks done kept, for the next start
    to resume; the server ends within about STOP_WAIT_S + GRACEFUL_S seconds."""
    with server_lock(root):
        app = create_app(root, **options)
        where = f"http://{host}:{port}/"
        print(f"pistonnes serve: {where} (state in {root}/)", flush=True)
        if not listens_on_loopback(host):
            print(
                f"pistonnes serve: listening on {host}, beyond loopback, without TLS; expected a reverse proxy in front (README)",
                file=sys.stderr,
                flush=True,
            )
        if not app.state.service.store.tokens():
            print(f"pistonnes serve: no tokens yet; make one with: pistonnes token add NAME --root {root}", flush=True)
        config = uvicorn.Config(app, host=host, port=port, log_level="warning", timeout_graceful_shutdown=GRACEFUL_S)
        worker = app.state.service.worker
        try:
            _Server(config, worker).run()  # SIGTERM: uvicorn raises it again at the end, which ends the process
        except KeyboardInterrupt:  # SIGINT, raised again the same way
            _exit_if_busy(worker, 130)
            raise
        _exit_if_busy(worker, 0)


def _exit_if_busy(worker: Worker, status: int) -> None:
    """End the process now where the job thread still waits for a chunk in flight: the
    job is back in the queue and its manifest has the chunks done, and the interpreter's
    exit would otherwise wait for the executor's threads to end that chunk."""
    if not worker.stopped:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)


__all__ = ["DEFAULT_MAX_DESIGNS", "DEFAULT_ROOT", "Service", "create_app", "serve"]
