"""The sweep service as a real process (``pistonnes serve`` on 127.0.0.1, a free port,
stopped by its pid): a SIGKILL mid-job and a restart lose no job and run none twice,
the resumed dataset equals a command-line run's value for value; the command-line
client; load (50 pollers and 10 submissions while a sweep runs) without an error; a
client that drops its event stream does not disturb the job."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

pytest.importorskip("fastapi", reason="the service extra is not installed (pip install -e '.[service]')")
pytest.importorskip("uvicorn", reason="the service extra is not installed (pip install -e '.[service]')")
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads processes from /proc")

import pistonnes  # noqa: E402
from benchmarks.service_load import load  # noqa: E402
from tests.service_helpers import Server, long_sweep, make_token, request, smoke, wait_state  # noqa: E402


def pistonnes_cli(*args: str, env: dict | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pistonnes", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )


def test_a_killed_server_resumes_its_job_from_the_manifest_and_loses_none(tmp_path):
    """SIGKILL during a running job, then a new server on the same folder: the job goes
    on from its manifest (chunks found done are not run again) and ends succeeded with
    the dataset of a command-line run, value for value; the queued job stays queued
    until then and runs once."""
    root = tmp_path / "service"
    token = make_token(root, "alice")
    server = Server(root)
    try:
        status, first = request(f"{server.url}/api/sweeps?name=long.toml", token, "POST", long_sweep().encode())
        assert status == 201, first
        status, second = request(f"{server.url}/api/sweeps?name=smoke.toml", token, "POST", smoke().encode())
        assert status == 201, second
        seen = wait_state(server.url, token, first["id"], ("running",), at_least=1, timeout_s=300)
        assert seen["chunks_done"] < seen["chunks_total"], "killed mid-job"
    finally:
        server.kill()
    server = Server(root)
    try:
        done = wait_state(server.url, token, first["id"], ("succeeded", "failed"), timeout_s=600)
        other = wait_state(server.url, token, second["id"], ("succeeded", "failed"), timeout_s=300)
    finally:
        assert server.stop(), server.output()
    assert done["state"] == "succeeded", done
    assert done["attempts"] == 2 and done["chunks_resumed"] >= 1, "resumed, not started again"
    assert other["state"] == "succeeded" and other["attempts"] == 1, "the queued job ran once"
    cfg = tmp_path / "long.toml"
    cfg.write_text(long_sweep())
    out = pistonnes_cli("sweep", str(cfg), "--out", str(tmp_path / "cli"), "--device", "cpu", "--quiet", timeout=600)
    assert out.returncode == 0, out.stderr
    job = root / "jobs" / first["id"]
    pd.testing.assert_frame_equal(pistonnes.read_sweep(job), pistonnes.read_sweep(tmp_path / "cli"), check_exact=True)
    base = [
        pd.read_parquet(f / "baselines.parquet").sort_values("op_id", ignore_index=True)
        for f in (job, tmp_path / "cli")
    ]
    pd.testing.assert_frame_equal(*base, check_exact=True)


def test_a_server_stopped_by_sigterm_puts_its_running_job_back_in_the_queue(tmp_path):
    """SIGTERM: the running job stops between chunks and waits, queued, for the next
    start, which finishes it from its manifest."""
    from pistonnes.service.store import Store

    root = tmp_path / "service"
    token = make_token(root, "alice")
    server = Server(root)
    try:
        status, job = request(f"{server.url}/api/sweeps?name=long.toml", token, "POST", long_sweep().encode())
        assert status == 201, job
        wait_state(server.url, token, job["id"], ("running",), at_least=1)
    finally:
        assert server.stop(), server.output()
    stopped = Store(root).job(job["id"])
    assert stopped.state == "queued" and 1 <= stopped.chunks_done < stopped.chunks_total, stopped
    server = Server(root)
    try:
        done = wait_state(server.url, token, job["id"], ("succeeded", "failed"), timeout_s=600)
    finally:
        assert server.stop(), server.output()
    assert done["state"] == "succeeded" and done["attempts"] == 2 and done["chunks_resumed"] >= 1


def test_the_command_line_client_submits_waits_lists_and_fetches(tmp_path):
    root = tmp_path / "service"
    token = make_token(root, "alice")
    listed = pistonnes_cli("token", "list", "--root", str(root))
    assert listed.returncode == 0 and listed.stdout.startswith("alice ") and token not in listed.stdout
    cfg = tmp_path / "smoke.toml"
    cfg.write_text(smoke(maps='[["k_t", "speed_rpm"]]'))
    server = Server(root)
    try:
        env = {"PISTONNES_TOKEN": token, "PISTONNES_SERVER": server.url}
        out = pistonnes_cli("submit", str(cfg), "--wait", env=env)
        assert out.returncode == 0, out.stderr
        job_id = out.stdout.split()[3]
        assert f"pistonnes submit: job {job_id} queued (36 designs)" in out.stdout
        assert "36/36 designs 100.0 %" in out.stderr, "progress shown while waiting"
        ok = int((pistonnes.read_sweep(root / "jobs" / job_id)["status"] == "ok").sum())
        assert f"job {job_id} succeeded: 36 designs ({ok} ok" in out.stdout, "the status counts, ok first"
        jobs = pistonnes_cli("jobs", env=env)
        assert jobs.returncode == 0 and jobs.stdout.startswith(f"{job_id}  succeeded") and "smoke.toml" in jobs.stdout
        fetched = pistonnes_cli("fetch", job_id, "--out", str(tmp_path / "got"), env=env)
        assert fetched.returncode == 0, fetched.stderr
        got = pd.read_parquet(tmp_path / "got" / "designs.parquet")
        pd.testing.assert_frame_equal(got, pistonnes.read_sweep(root / "jobs" / job_id), check_exact=True)
        assert len(list((tmp_path / "got" / "plots").glob("*.png"))) == 1
        assert (tmp_path / "got" / "baselines.parquet").exists()
        revoked = pistonnes_cli("token", "revoke", "alice", "--root", str(root))
        assert revoked.returncode == 0
        refused = pistonnes_cli("jobs", env=env)
        assert refused.returncode == 2 and refused.stderr.startswith("pistonnes: error: unknown or revoked token")
    finally:
        assert server.stop(), server.output()


def test_fifty_pollers_and_ten_submissions_while_a_sweep_runs_get_no_error(tmp_path):
    """Bounded in time, loopback only; the latencies are benchmarks/service_load.py's
    to print (RESULTS.md), not this test's to judge."""
    root = tmp_path / "service"
    token = make_token(root, "alice")
    server = Server(root)
    try:
        status, job = request(f"{server.url}/api/sweeps?name=long.toml", token, "POST", long_sweep().encode())
        assert status == 201
        wait_state(server.url, token, job["id"], ("running",), at_least=1)
        r = load(server.url, token, job["id"], smoke(), clients=50, requests=20, submissions=10, deadline_s=240)
        assert r.finished, "every client ended in time"
        assert r.errors == []
        assert len(r.latencies_s) == 50 * 20 and len(r.submitted) == 10
        listed = request(f"{server.url}/api/sweeps", token)[1]["sweeps"]
        assert listed[0]["id"] == job["id"] and {j["id"] for j in listed[1:]} == set(r.submitted)
        assert listed[0]["state"] in ("running", "succeeded"), "the sweep ran on"
        assert sum(j["state"] == "running" for j in listed) <= 1, "one job at a time"
        assert {j["state"] for j in listed[1:]} <= {"queued", "running", "succeeded"}
        print(f"status latency under load: p50 {1e3 * r.percentile(50):.1f} ms, p99 {1e3 * r.percentile(99):.1f} ms")
    finally:
        assert server.stop(), server.output()


def test_a_client_that_drops_its_event_stream_does_not_disturb_the_job(tmp_path):
    root = tmp_path / "service"
    token = make_token(root, "alice")
    server = Server(root)
    try:
        status, job = request(f"{server.url}/api/sweeps?name=smoke.toml", token, "POST", smoke(cycles=10).encode())
        assert status == 201
        for _ in range(3):  # three clients, each gone after its first event
            with socket.create_connection(("127.0.0.1", server.port), timeout=30) as s:
                s.sendall(
                    f"GET /api/sweeps/{job['id']}/events HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {token}\r\n\r\n".encode()
                )
                first = s.recv(4096)
                assert b" 200 " in first.split(b"\r\n")[0] and b"text/event-stream" in first
        done = wait_state(server.url, token, job["id"], ("succeeded", "failed"), timeout_s=300)
        assert done["state"] == "succeeded" and done["attempts"] == 1
        assert request(f"{server.url}/api/health")[0] == 200
    finally:
        assert server.stop(), server.output()


def test_a_second_server_on_the_same_root_is_refused_in_one_line(tmp_path):
    root = tmp_path / "service"
    server = Server(root)
    try:
        out = pistonnes_cli("serve", "--root", str(root), "--port", "1", timeout=60)
        assert out.returncode == 2
        assert out.stderr.strip() == (
            f"pistonnes: error: --root {str(root)!r} is in use by a running pistonnes serve (pid {server.proc.pid}); expected a root no other server uses"
        )
    finally:
        assert server.stop(), server.output()


def test_serve_with_an_executor_not_registered_says_so_in_one_line(tmp_path):
    """serve's --executor takes the registry's names, as sweep's does: argparse refuses
    another with its one line, the choices listed."""
    out = pistonnes_cli("serve", "--root", str(tmp_path / "s"), "--executor", "dask", "--address", "x:1", timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip() == (
        "pistonnes: error: argument --executor: invalid choice: 'dask' (choose from 'local', 'processes', 'ray')"
        " (see pistonnes serve --help)"
    )
    assert not Path(tmp_path / "s").exists(), "nothing written"


def _sigterm_and_poll(server: Server, limit_s: float = 10.0) -> tuple[float, list[str]]:
    """SIGTERM, then /api/health polled every 0.1 s until the process ends (bounded):
    the seconds it took to end and what each poll got ('ok', or the error's name)."""
    t0 = time.monotonic()
    os.kill(server.proc.pid, signal.SIGTERM)
    seen = []
    while server.proc.poll() is None and time.monotonic() - t0 < limit_s:
        try:
            seen.append("ok" if request(f"{server.url}/api/health", timeout=1)[0] == 200 else "status")
        except OSError as exc:
            seen.append(type(getattr(exc, "reason", exc)).__name__)
        time.sleep(0.1)
    return time.monotonic() - t0, seen


def test_sigterm_mid_chunk_ends_the_server_in_seconds_and_the_next_start_resumes_the_job(tmp_path):
    """With a job in a long chunk and an event stream open: SIGTERM ends the server
    within 5 s (it was 31-32 s: the lifespan joined the job thread for up to 30 s after
    uvicorn had closed the socket), the socket answering until the job is back in the
    queue and refusing cleanly after; the chunks done are kept and the job is queued;
    the next start answers within 3 s and resumes it; each attempt keeps its own times."""
    root = tmp_path / "service"
    token = make_token(root, "alice")
    server = Server(root)
    try:
        status, job = request(f"{server.url}/api/sweeps?name=long.toml", token, "POST", long_sweep(400).encode())
        assert status == 201, job
        seen = wait_state(server.url, token, job["id"], ("running",), at_least=1, timeout_s=120)
        stream = socket.create_connection(("127.0.0.1", server.port), timeout=10)
        stream.sendall(
            f"GET /api/sweeps/{job['id']}/events HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {token}\r\n\r\n".encode()
        )
        assert b" 200 " in stream.recv(4096).split(b"\r\n")[0]
        took, polls = _sigterm_and_poll(server)
        stream.close()
    finally:
        clean = server.stop()
    print(f"SIGTERM to exit: {took:.2f} s; health polls: {polls}")
    assert clean and took < 5.0, (took, server.output())
    assert polls[:5] == ["ok"] * 5, "the socket answered after the signal"
    assert set(polls) <= {"ok", "ConnectionRefusedError"}, "then refused cleanly, never hung"
    from pistonnes.service.store import Store

    stopped = Store(root).job(job["id"])
    assert stopped.state == "queued" and stopped.chunks_done >= seen["chunks_done"], "back in the queue, chunks kept"
    assert [a.outcome for a in stopped.tries] == ["requeued"]
    t0 = time.monotonic()
    server = Server(root)
    started_s = time.monotonic() - t0
    try:
        again = wait_state(server.url, token, job["id"], ("running",), at_least=stopped.chunks_done, timeout_s=60)
        assert again["attempts"] == 2, again
        took_again, _ = _sigterm_and_poll(server)
    finally:
        assert server.stop(), server.output()
    print(f"start to /api/health answering: {started_s:.2f} s; second SIGTERM to exit: {took_again:.2f} s")
    assert started_s < 3.0 and took_again < 5.0
    final = Store(root).job(job["id"])
    first, second = final.tries
    assert (first.n, second.n) == (1, 2) and first.outcome == second.outcome == "requeued"
    assert first.queued_s < 2.0, "the first wait is the submission's, not overwritten by the second"
    assert second.queued_at == pytest.approx(first.ended_at, abs=1e-6) and second.queued_s >= started_s - 0.5
    assert first.run_s > 1.0 and second.run_s > 0.0
