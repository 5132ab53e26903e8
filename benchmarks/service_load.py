"""Load on the sweep service: many clients polling a running job's status while others
submit sweeps; prints the status latency (p50, p95, p99, max) and the error count.

    python -m benchmarks.service_load [--clients 50] [--requests 100] [--submissions 10]

It starts ``pistonnes serve`` on 127.0.0.1 at a free port over a temporary folder,
starts a long sweep (the smoke config with 60 evaluation cycles), loads the server from
this process's threads, and stops the server by its process id. Loopback only.
tests/test_service_server.py runs :func:`load` smaller, asserting only that no request
failed and that it ended in time (a timing is never a test: results in RESULTS.md).
"""

from __future__ import annotations

import argparse
import json
import random
import tempfile
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class LoadResult:
    latencies_s: list[float] = field(default_factory=list)  # status requests [s]
    errors: list[str] = field(default_factory=list)  # one line per failed request
    submitted: list[str] = field(default_factory=list)  # ids of the jobs submitted
    wall_s: float = 0.0
    finished: bool = False  # every client ended before the deadline

    def percentile(self, q: float) -> float:
        xs = sorted(self.latencies_s)
        return xs[min(len(xs) - 1, int(q / 100 * len(xs)))] if xs else float("nan")


def _call(url: str, token: str, method: str = "GET", body: bytes | None = None) -> tuple[int, bytes]:
    req = urllib.request.Request(url, data=body, method=method, headers={"Authorization": f"Bearer {token}"})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def load(
    url: str,
    token: str,
    job_id: str,
    submit_text: str,
    clients: int = 50,
    requests: int = 100,
    submissions: int = 10,
    deadline_s: float = 300.0,
    interval_s: float = 0.0,
) -> LoadResult:
    """``clients`` threads each GET the job's status ``requests`` times, one every
    ``interval_s`` [s] (0: back to back, the server saturated), while ``submissions``
    threads each POST ``submit_text`` once."""
    out = LoadResult()
    lock = threading.Lock()
    start = threading.Barrier(clients + submissions)

    def poll():
        start.wait()
        next_at = time.perf_counter() + interval_s * random.random()  # pollers out of step
        for _ in range(requests):
            time.sleep(max(0.0, next_at - time.perf_counter()))
            next_at += interval_s
            t0 = time.perf_counter()
            try:
                status, body = _call(f"{url}/api/sweeps/{job_id}", token)
                ok = status == 200 and json.loads(body)["id"] == job_id
            except (OSError, ValueError) as exc:
                status, ok = f"{type(exc).__name__}: {exc}", False
            dt = time.perf_counter() - t0
            with lock:
                out.latencies_s.append(dt)
                if not ok:
                    out.errors.append(f"status of {job_id}: {status}")

    def submit():
        start.wait()
        try:
            status, body = _call(f"{url}/api/sweeps?name=load.toml", token, "POST", submit_text.encode())
            ok = status == 201
        except OSError as exc:
            status, body, ok = f"{type(exc).__name__}: {exc}", b"", False
        with lock:
            if ok:
                out.submitted.append(json.loads(body)["id"])
            else:
                out.errors.append(f"submission: {status} {body[:200]!r}")

    threads = [threading.Thread(target=poll, daemon=True) for _ in range(clients)]
    threads += [threading.Thread(target=submit, daemon=True) for _ in range(submissions)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    end = time.monotonic() + deadline_s
    for t in threads:
        t.join(max(0.0, end - time.monotonic()))
    out.wall_s = time.perf_counter() - t0
    out.finished = not any(t.is_alive() for t in threads)
    return out


def main() -> None:
    from tests.service_helpers import Server, make_token, request, smoke, wait_state

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--requests", type=int, default=100, help="status requests per client")
    ap.add_argument("--submissions", type=int, default=10)
    ap.add_argument(
        "--interval", type=float, default=0.5, help="seconds between a client's polls (0: back to back; default 0.5)"
    )
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "service"
        token = make_token(root, "load")
        server = Server(root)
        try:
            status, job = request(f"{server.url}/api/sweeps?name=long.toml", token, "POST", smoke(cycles=60).encode())
            assert status == 201, job
            wait_state(server.url, token, job["id"], ("running",), at_least=1)
            r = load(
                server.url, token, job["id"], smoke(), args.clients, args.requests, args.submissions, 600, args.interval
            )
            still = request(f"{server.url}/api/sweeps/{job['id']}", token)[1]["state"]
        finally:
            server.stop()
    n = len(r.latencies_s)
    print(
        f"{args.clients} clients x {args.requests} status requests, one every {args.interval:g} s each"
        f" ({n} in {r.wall_s:.1f} s, {n / r.wall_s:.0f}/s)"
        f" and {args.submissions} submissions while a sweep ran (still {still} at the end): {len(r.errors)} errors"
    )
    print(
        "status latency: p50 {:.1f} ms, p95 {:.1f} ms, p99 {:.1f} ms, max {:.1f} ms".format(
            *(1e3 * r.percentile(q) for q in (50, 95, 99)), 1e3 * max(r.latencies_s)
        )
    )


if __name__ == "__main__":
    main()
