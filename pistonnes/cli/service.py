"""The service's commands: ``serve``, ``token``, ``submit``, ``jobs`` and ``fetch``.

``register(subparsers)`` adds them to the ``pistonnes`` parser (pistonnes.cli.main); errors
end as its other errors do, one line and exit status 2. The client commands take the
token from ``PISTONNES_TOKEN`` and the server from ``--server`` (default
``PISTONNES_SERVER``, else http://127.0.0.1:8765). ``submit --wait`` exits 0 when the
job succeeds and 1 when it fails or is cancelled, after printing its error.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from pistonnes.cli.executor_flags import add_executor_flags, executor_options
from pistonnes.errors import ServiceError
from pistonnes.service.jobs import DEFAULT_MAX_DESIGNS, MAX_CONFIG_BYTES

TOKEN_VARIABLE = "PISTONNES_TOKEN"
SERVER_VARIABLE = "PISTONNES_SERVER"
DEFAULT_PORT = 8765
EXIT_JOB_FAILED = 1


def _default_server() -> str:
    return os.environ.get(SERVER_VARIABLE) or f"http://127.0.0.1:{DEFAULT_PORT}"


def _root(args) -> Path:
    from pistonnes.service.app import DEFAULT_ROOT

    return Path(args.root) if args.root else DEFAULT_ROOT


def _client(args):
    from pistonnes.service.client import Client

    token = os.environ.get(TOKEN_VARIABLE)
    if not token:
        raise ServiceError(
            f"{TOKEN_VARIABLE} is not set; expected a token from pistonnes token add NAME (on the server's machine)"
        )
    return Client(args.server or _default_server(), token)


# ---------------------------------------------------------------------- serve


def cmd_serve(args) -> int:
    from pistonnes.sweep.executors import check_executor

    try:
        from pistonnes.service.app import serve
    except ModuleNotFoundError as exc:
        raise ServiceError(
            f"pistonnes serve needs the service extra ({exc.name} is not installed); expected pip install -c requirements.lock -e '.[service]'"
        ) from None

    if not 1 <= args.port <= 65535:
        raise ServiceError(f"--port {args.port}: expected a port number from 1 to 65535")
    if args.max_designs < 1:
        raise ServiceError(f"--max-designs {args.max_designs}: expected an integer >= 1")
    if args.traces and not Path(args.traces).is_dir():
        raise ServiceError(f"--traces {args.traces!r}: not a folder; expected the folder of the trace files")
    options = executor_options(args)
    check_executor(args.executor, options)  # an option not the executor's, or a cluster not there: before serving
    serve(
        _root(args),
        args.host,
        args.port,
        executor=args.executor,
        executor_options=options,
        max_designs=args.max_designs,
        traces=args.traces,
    )
    return 0


# ---------------------------------------------------------------------- token


def cmd_token(args) -> int:
    from pistonnes.service.store import DATABASE, Store
    from pistonnes.service.tokens import add_token, check_name, revoke_token

    root = _root(args)
    if args.action != "list":
        check_name(args.name)
    if args.action != "add" and not (root / DATABASE).exists():
        raise ServiceError(
            f"--root {str(root)!r} holds no service state (no {DATABASE}); expected the --root of a pistonnes serve"
        )
    store = Store(root)
    if args.action == "add":
        token = add_token(store, args.name, admin=args.admin)
        kind = "admin token" if args.admin else "token"
        print(token)
        print(f"pistonnes token: {kind} {args.name!r} made; it is shown this once (stored hashed)", file=sys.stderr)
    elif args.action == "revoke":
        revoke_token(store, args.name)
        print(f"pistonnes token: {args.name!r} revoked")
    else:
        import datetime

        rows = store.tokens()
        if not rows:
            print(f"no tokens in {store.path}")
        for t in rows:
            made = datetime.datetime.fromtimestamp(t.created_at, datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
            print(f"{t.name:24s} {'admin' if t.admin else 'user':6s} made {made}")
    return 0


# --------------------------------------------------------------------- client


def _status_line(s: dict) -> str:
    done, total = s["designs_done"], s["designs_total"]
    eta = f", ETA {s['eta_s']:.0f} s" if s.get("eta_s") is not None and s["state"] == "running" else ""
    phase = f" ({s['phase']})" if s.get("phase") and s["state"] == "running" else ""
    return f"{s['id']}  {s['state']:9s} {done:,}/{total:,} designs {100 * s['fraction']:5.1f} %{phase}{eta}"


def _summary(s: dict) -> str:
    counts = ", ".join(f"{v:,} {k}" for k, v in sorted(s["status_counts"].items(), key=lambda kv: -kv[1]))
    t = s["timings"]
    times = ", ".join(
        f"{label} {t[key]:.1f} s"
        for key, label in (
            ("compile_s", "compile"),
            ("kernels_s", "kernels"),
            ("writing_s", "writing"),
            ("maps_s", "maps"),
        )
        if t.get(key) is not None
    )
    wall = f" in {t['wall_s']:.1f} s" if t.get("wall_s") is not None else ""
    return f"pistonnes submit: job {s['id']} {s['state']}: {s['designs_total']:,} designs ({counts}){wall} ({times})"


def _wait(client, job: dict) -> dict:
    """Follow the job's events to its end, showing its progress on stderr."""
    tty = sys.stderr.isatty()
    last = job
    shown = None
    for status in client.events(job["id"]):
        last = status
        line = _status_line(status)
        if line != shown:
            sys.stderr.write(("\r" + line + "   ") if tty else line + "\n")
            sys.stderr.flush()
            shown = line
    if tty:
        sys.stderr.write("\n")
    return last


def cmd_submit(args) -> int:
    from pistonnes.io.config import load_config_file

    path = Path(args.config)
    size = path.stat().st_size if path.is_file() else 0
    if size > MAX_CONFIG_BYTES:  # the server's line, without sending it
        raise ServiceError(f"the config is {size:,} bytes; expected at most {MAX_CONFIG_BYTES:,} (a TOML config)")
    load_config_file(path)  # the command line's own check, file and line, before anything is sent
    client = _client(args)
    job = client.submit(path.read_text(), name=path.name)
    print(
        f"pistonnes submit: job {job['id']} {job['state']} ({job['designs_total']:,} designs) on {client.server}",
        flush=True,
    )
    if not args.wait:
        return 0
    final = _wait(client, job)
    if final["state"] != "succeeded":
        final = client.status(job["id"])
    if final["state"] == "succeeded":
        print(_summary(final))
        print(f"  fetch the results: pistonnes fetch {final['id']} --out DIR --server {client.server}")
        return 0
    why = f": {final['error']}" if final.get("error") else ""
    print(f"pistonnes submit: job {final['id']} {final['state']}{why}", file=sys.stderr)
    return EXIT_JOB_FAILED


def cmd_jobs(args) -> int:
    jobs = _client(args).jobs()
    if not jobs:
        print("no jobs")
    for s in jobs:
        error = f"  {s['error']}" if s.get("error") else ""
        print(f"{_status_line(s)}  {s['name']}{error}")
    return 0


def cmd_fetch(args) -> int:
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ServiceError(f"--out {str(out)!r} is a file: expected a folder (existing or new)")
    files = _client(args).fetch(args.id, out)
    print(f"pistonnes fetch: {len(files)} file(s) in {out}/ (designs.parquet, baselines.parquet, plots/)")
    return 0


# ------------------------------------------------------------------- register


def register(subparsers) -> None:
    """Add serve, token, submit, jobs and fetch to the ``pistonnes`` parser."""
    p = subparsers.add_parser("serve", help="run the sweep service: an HTTP API and a web page over a queue of jobs")
    p.add_argument("--root", help="folder of the service's state (default: results/service)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default: 127.0.0.1, loopback only)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default: {DEFAULT_PORT})")
    add_executor_flags(p, warm_for="between jobs", ended_with="each job")
    p.add_argument(
        "--max-designs",
        type=int,
        default=DEFAULT_MAX_DESIGNS,
        help=f"the most designs one job may sweep (default: {DEFAULT_MAX_DESIGNS:,})",
    )
    p.add_argument("--traces", help="folder that configs' trace files are read from (default: none allowed)")
    p.set_defaults(func=cmd_serve)

    p = subparsers.add_parser("token", help="add, list or revoke the service's bearer tokens")
    actions = p.add_subparsers(dest="action", required=True)
    a = actions.add_parser("add", help="make a token for NAME and print it once")
    a.add_argument("name")
    a.add_argument("--admin", action="store_true", help="sees and acts on every job")
    a.add_argument("--root", help="folder of the service's state (default: results/service)")
    a = actions.add_parser("list", help="the tokens' names")
    a.add_argument("--root", help="folder of the service's state (default: results/service)")
    a = actions.add_parser("revoke", help="revoke NAME's token")
    a.add_argument("name")
    a.add_argument("--root", help="folder of the service's state (default: results/service)")
    p.set_defaults(func=cmd_token)

    server = {"default": None, "help": "the service's URL (default: $PISTONNES_SERVER or http://127.0.0.1:8765)"}
    p = subparsers.add_parser("submit", help="submit a sweep config to a pistonnes service (token: PISTONNES_TOKEN)")
    p.add_argument("config", help="TOML config with a [sweep] section")
    p.add_argument("--server", **server)
    p.add_argument("--wait", action="store_true", help="show its progress until it ends")
    p.set_defaults(func=cmd_submit)

    p = subparsers.add_parser("jobs", help="your jobs on a pistonnes service")
    p.add_argument("--server", **server)
    p.set_defaults(func=cmd_jobs)

    p = subparsers.add_parser("fetch", help="download a finished job's dataset, baselines and maps")
    p.add_argument("id", help="the job's id")
    p.add_argument("--out", required=True, help="folder to write into")
    p.add_argument("--server", **server)
    p.set_defaults(func=cmd_fetch)
