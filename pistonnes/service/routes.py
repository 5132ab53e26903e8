"""Every route of the service, in one table (:data:`ROUTES`), and their handlers.

JSON under ``/api``; every route but ``/api/health``, ``/metrics`` (loopback only) and
the web page needs ``Authorization: Bearer TOKEN``. A job is visible to its owner (the
token's name) and to admins; to anyone else it does not exist (404). Errors are
``{"detail": one line}`` with a 4xx status: 401 no or unknown token, 404 no such job (or
file), 409 not in a state that allows it, 413 too large, 422 a bad config or query.
"""

from __future__ import annotations

import asyncio
import json
import shutil
from dataclasses import dataclass
from importlib import resources

from fastapi import HTTPException, Query, Request
from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse, Response, StreamingResponse
from starlette.concurrency import run_in_threadpool

from pistonnes import __version__
from pistonnes.config.plots import MAX_BEST_N
from pistonnes.errors import ServiceError
from pistonnes.service.jobs import MAX_CONFIG_BYTES, check_submission, job_folder, new_job_id
from pistonnes.service.loopback import is_loopback_address
from pistonnes.service.results import best_json, export_designs, plot_names, plot_path, status_json
from pistonnes.service.store import FINAL, STATES, JobRow
from pistonnes.service.tokens import authenticate

# The status routes are coroutines: two indexed SQLite reads (WAL: never blocked by the
# job thread's writes) are quicker on the event loop than a hop to the thread pool, and
# most of the load is theirs. Routes that read files run in the thread pool.
EVENT_POLL_S = 0.25  # how often an event stream looks for progress [s]
MAX_NAME_CHARS = 1000  # of ?name= as sent (what is kept: the first 100 characters of its file name)
HEARTBEAT_S = 15.0  # a comment line this often keeps proxies from closing a quiet stream [s]


@dataclass(frozen=True)
class Route:
    method: str
    path: str
    handler: object
    summary: str


def _service(request: Request):
    return request.app.state.service


def _caller(request: Request):
    """The token row of the request's bearer token; 401 without a known one."""
    header = request.headers.get("authorization")
    who = authenticate(_service(request).store, header)
    if who is None:
        detail = (
            "missing Authorization header; expected 'Authorization: Bearer TOKEN' (a token from pistonnes token add)"
            if not header
            else "unknown or revoked token; expected 'Authorization: Bearer TOKEN' with a token from pistonnes token add"
        )
        raise HTTPException(401, detail, headers={"WWW-Authenticate": "Bearer"})
    return who


def _job(request: Request, job_id: str) -> JobRow:
    """The job ``job_id`` if the caller may see it (404 otherwise: others' jobs are not there)."""
    who = _caller(request)
    job = _service(request).store.job(job_id)
    if job is None or not (who.admin or job.owner == who.name):
        raise HTTPException(404, f"no job {job_id!r} among this token's jobs; expected an id from GET /api/sweeps")
    return job


def _finished(job: JobRow) -> None:
    if job.state != "succeeded":
        raise HTTPException(409, f"job {job.id!r} is {job.state}; expected a job that succeeded")


# ------------------------------------------------------------------ handlers


def health(request: Request):
    return {"status": "ok", "version": __version__}


def metrics(request: Request):
    """Prometheus text: jobs by state, queue length, designs integrated, designs/s."""
    host = request.client.host if request.client else ""
    if not is_loopback_address(host):
        raise HTTPException(403, f"/metrics from {host or 'an unknown address'}: expected a loopback client")
    svc = _service(request)
    counts = svc.store.counts()
    lines = [
        "# HELP pistonnes_jobs Jobs by state.",
        "# TYPE pistonnes_jobs gauge",
        *(f'pistonnes_jobs{{state="{s}"}} {counts[s]}' for s in STATES),
        "# HELP pistonnes_queue_length Jobs waiting to run.",
        "# TYPE pistonnes_queue_length gauge",
        f"pistonnes_queue_length {counts['queued']}",
        "# HELP pistonnes_designs_integrated Design rows integrated in the jobs held (a deleted job's leave it).",
        "# TYPE pistonnes_designs_integrated gauge",
        f"pistonnes_designs_integrated {svc.store.designs_integrated()}",
        "# HELP pistonnes_designs_per_second Rate of the running job (0 when idle) [designs/s].",
        "# TYPE pistonnes_designs_per_second gauge",
        f"pistonnes_designs_per_second {svc.worker.designs_per_s:.6g}",
    ]
    return PlainTextResponse("\n".join(lines) + "\n", media_type="text/plain; version=0.0.4")


def _too_large(size: str) -> ServiceError:
    return ServiceError(f"the config is {size}; expected at most {MAX_CONFIG_BYTES:,} (a TOML config)", 413)


async def read_config_body(request: Request) -> bytes:
    """The request's body, refused (413) as soon as it is known to be over
    MAX_CONFIG_BYTES: a declared Content-Length before a byte of the body is read, a
    chunked body once it passes the limit (what was read is at most the limit and one
    chunk, never the whole of a large upload)."""
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > MAX_CONFIG_BYTES:
        raise _too_large(f"{int(declared):,} bytes")
    body = bytearray()
    async for chunk in request.stream():
        body += chunk
        if len(body) > MAX_CONFIG_BYTES:
            raise _too_large(f"over {MAX_CONFIG_BYTES:,} bytes ({len(body):,} read when it was cut off)")
    return bytes(body)


NAME_QUERY = Query(
    "config.toml",
    max_length=MAX_NAME_CHARS,
    pattern=r"^[^\x00-\x1f\x7f]*$",  # no control characters: it starts the one-line errors
    description="the file the config came from, named in its errors",
)
METRIC_QUERY = Query(
    "severity_top",
    min_length=1,
    max_length=64,
    pattern=r"^[A-Za-z0-9_]+$",
    description="the criterion that ranks the designs (severity_top or dV_severity_top, ...)",
)
N_QUERY = Query(3, ge=1, le=MAX_BEST_N, description="designs listed per operating point")


async def submit(request: Request, name: str = NAME_QUERY):
    """POST /api/sweeps: the body is a TOML config; ``?name=`` the file it came from."""
    who = await run_in_threadpool(_caller, request)
    body = await read_config_body(request)
    name = name.replace("\\", "/").rsplit("/", 1)[-1][:100] or "config.toml"
    svc = _service(request)
    sub = await run_in_threadpool(check_submission, body, name, svc.max_designs, svc.traces)
    job = await run_in_threadpool(svc.store.add_job, new_job_id(), who.name, sub.name, sub.text, sub.designs_total)
    svc.worker.wake()
    return JSONResponse(status_json(job), status_code=201, headers={"Location": f"/api/sweeps/{job.id}"})


async def list_sweeps(request: Request):
    who = _caller(request)
    store = _service(request).store
    return {"sweeps": [status_json(j) for j in store.jobs(None if who.admin else who.name)]}


async def get_sweep(request: Request, job_id: str):
    return status_json(_job(request, job_id))


async def events(request: Request, job_id: str):
    """Server-sent events: ``progress`` (the status JSON) at each change, ``end`` once the
    job is over. A client that goes away ends only its stream, never the job; a server
    that stops ends every stream (no ``end``), so that its shutdown waits for none."""
    await run_in_threadpool(_job, request, job_id)
    store, worker = _service(request).store, _service(request).worker

    async def stream():
        last, quiet = None, 0.0
        while not worker.stopping:
            job = await run_in_threadpool(store.job, job_id)
            if job is None:
                yield f"event: end\ndata: {json.dumps({'id': job_id, 'state': 'deleted'})}\n\n"
                return
            payload = json.dumps(status_json(job), sort_keys=True)
            if job.state in FINAL:
                yield f"event: end\ndata: {payload}\n\n"
                return
            if payload != last:
                yield f"event: progress\ndata: {payload}\n\n"
                last, quiet = payload, 0.0
            elif quiet >= HEARTBEAT_S:
                yield ": still running\n\n"
                quiet = 0.0
            await asyncio.sleep(EVENT_POLL_S)
            quiet += EVENT_POLL_S

    return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})


def cancel(request: Request, job_id: str):
    job = _job(request, job_id)
    svc = _service(request)
    if job.state in FINAL:
        raise HTTPException(409, f"job {job_id!r} is {job.state}; expected a queued or running job")
    if svc.store.request_cancel(job_id) == "running":
        svc.worker.cancel(job_id)
    return status_json(svc.store.job(job_id))


def delete(request: Request, job_id: str):
    job = _job(request, job_id)
    svc = _service(request)
    if job.state == "running" or not svc.store.delete_job(job_id):
        raise HTTPException(409, f"job {job_id!r} is running; expected it cancelled (POST .../cancel) first")
    shutil.rmtree(job_folder(svc.root, job_id), ignore_errors=True)
    shutil.rmtree(svc.cache / job_id, ignore_errors=True)
    return Response(status_code=204)


def designs_parquet(request: Request, job_id: str):
    job = _job(request, job_id)
    _finished(job)
    svc = _service(request)
    path = export_designs(job_folder(svc.root, job_id), svc.cache / job_id)
    return FileResponse(path, media_type="application/vnd.apache.parquet", filename=f"{job_id}-designs.parquet")


def baselines_parquet(request: Request, job_id: str):
    job = _job(request, job_id)
    _finished(job)
    path = job_folder(_service(request).root, job_id) / "baselines.parquet"
    return FileResponse(path, media_type="application/vnd.apache.parquet", filename=f"{job_id}-baselines.parquet")


def best(request: Request, job_id: str, metric: str = METRIC_QUERY, n: int = N_QUERY):
    """?metric=severity_top (or dV_severity_top) & n=3: the best designs, best first."""
    job = _job(request, job_id)
    _finished(job)
    return best_json(job_folder(_service(request).root, job_id), metric.removeprefix("dV_"), n)


def plots(request: Request, job_id: str):
    job = _job(request, job_id)
    names = plot_names(job_folder(_service(request).root, job_id))
    return {"plots": [{"name": n, "url": f"/api/sweeps/{job.id}/plots/{n}.png"} for n in names]}


def plot(request: Request, job_id: str, name: str):
    _job(request, job_id)
    path = plot_path(job_folder(_service(request).root, job_id), name)
    if path is None:
        raise HTTPException(404, f"no map {name!r} for job {job_id!r}; expected a name from GET .../plots")
    return FileResponse(path, media_type="image/png")


WEB_FILES = {"app.js": "text/javascript", "style.css": "text/css"}


def index(request: Request):
    return Response(resources.files(__package__).joinpath("web/index.html").read_bytes(), media_type="text/html")


def web_file(request: Request, name: str):
    if name not in WEB_FILES:
        raise HTTPException(404, f"no file {name!r}; expected one of {', '.join(WEB_FILES)}")
    return Response(resources.files(__package__).joinpath(f"web/{name}").read_bytes(), media_type=WEB_FILES[name])


ROUTES = [
    Route("GET", "/api/health", health, "the server is up (no token)"),
    Route("GET", "/metrics", metrics, "Prometheus metrics (no token, loopback only)"),
    Route("POST", "/api/sweeps", submit, "submit a TOML config: 201 with the job"),
    Route("GET", "/api/sweeps", list_sweeps, "the caller's jobs"),
    Route("GET", "/api/sweeps/{job_id}", get_sweep, "a job's state, progress, counts, timings, error"),
    Route("GET", "/api/sweeps/{job_id}/events", events, "server-sent events of progress until the job ends"),
    Route("POST", "/api/sweeps/{job_id}/cancel", cancel, "cancel a queued or running job"),
    Route("DELETE", "/api/sweeps/{job_id}", delete, "delete a job and its results (not while running)"),
    Route("GET", "/api/sweeps/{job_id}/designs.parquet", designs_parquet, "the whole dataset as one Parquet file"),
    Route("GET", "/api/sweeps/{job_id}/baselines.parquet", baselines_parquet, "the 2-DOF baselines"),
    Route("GET", "/api/sweeps/{job_id}/best", best, "the best designs (?metric=, ?n=)"),
    Route("GET", "/api/sweeps/{job_id}/plots", plots, "the job's maps"),
    Route("GET", "/api/sweeps/{job_id}/plots/{name}.png", plot, "one map"),
    Route("GET", "/", index, "the web page"),
    Route("GET", "/web/{name}", web_file, "the web page's script and style"),
]


def service_error_status(exc: ServiceError) -> int:
    return exc.status or 422


def validation_detail(errors: list[dict]) -> str:
    """A request FastAPI refused (a query parameter out of its bounds, say) in one line:
    the parameter, the value sent and what was expected."""
    first = errors[0] if errors else {}
    loc = [str(p) for p in first.get("loc", ())]
    where = f"{loc[0]} parameter {'.'.join(loc[1:])}" if len(loc) > 1 else ".".join(loc) or "the request"
    msg = (
        str(first.get("msg", "invalid request"))
        .replace("Input should be", "expected")
        .replace("String should", "expected it to")
    )
    if "input" not in first or first.get("type") == "missing":
        return f"{where}: {msg}"
    value = str(first["input"])
    shown = value if len(value) <= 60 else value[:57] + "..."
    return f"{where} = {shown!r}: {msg}"
