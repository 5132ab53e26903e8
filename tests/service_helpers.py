"""Servers for the service's tests: ``pistonnes serve`` started on 127.0.0.1 at a free
port in a session of its own, waited for (bounded), and stopped by its process id;
configs of the smoke sweep with fewer or no maps (drawing is most of a smoke job's time).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

from tests import processes

ROOT = Path(__file__).resolve().parents[1]
SMOKE_TEXT = (ROOT / "configs" / "smoke.toml").read_text()
SMOKE_MAPS = 'maps = [["k_t", "c_t"], ["k_t", "speed_rpm"]]'
START_S = 60.0  # for a server to answer /api/health on a busy machine
STOP_S = 30.0  # for it to end after SIGTERM before SIGKILL (it ends in about 2 s: docs/service.md)


def smoke(maps: str = "[]", cycles: int | None = None) -> str:
    """The smoke config (36 designs) with ``[plots] maps = maps`` and, where given,
    ``eval_cycles`` evaluation cycles of one start (more: a longer job)."""
    text = SMOKE_TEXT.replace(SMOKE_MAPS, f"maps = {maps}")
    if cycles is not None:  # one start a design, so that a job's length is set by its cycles alone
        text = text.replace("eval_cycles = 2", f"eval_cycles = {cycles}\nreplicates = 1")
    return text


def long_sweep(cycles: int = 30) -> str:
    """144 designs (six stiffnesses, six dampings) of ``cycles`` evaluation cycles: on two
    cores eight chunks (the most the default chunking makes there) of a few seconds each,
    so that a stop or a cancel lands mid-job with chunks left beyond the four in flight."""
    return (
        smoke(cycles=cycles)
        .replace("k_t = [20.0, 65.0, 110.0]", "k_t = [20.0, 42.0, 65.0, 87.0, 110.0, 130.0]")
        .replace("c_t = [0.0, 0.01, 0.02]", "c_t = [0.0, 0.005, 0.01, 0.015, 0.02, 0.025]")
    )


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """A ``pistonnes serve`` process on 127.0.0.1 over ``root``."""

    def __init__(self, root: Path, *args: str, env: dict | None = None):
        self.root, self.port = Path(root), free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log = open(self.root.parent / f"server-{self.port}.log", "w")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "pistonnes", "serve", "--root", str(root), "--port", str(self.port), *args],
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            env={**os.environ, **(env or {})},
        )
        self.below: list[processes.Proc] = []
        self.wait_ready()

    def wait_ready(self) -> None:
        deadline = time.monotonic() + START_S
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"pistonnes serve ended ({self.proc.returncode}): {self.output()}")
            try:
                with urllib.request.urlopen(self.url + "/api/health", timeout=2) as r:
                    if r.status == 200:
                        return
            except (urllib.error.URLError, OSError):
                time.sleep(0.1)
        self.kill()
        raise AssertionError(f"pistonnes serve did not answer in {START_S:.0f} s: {self.output()}")

    def output(self) -> str:
        self.log.flush()
        return (self.root.parent / f"server-{self.port}.log").read_text()[-3000:]

    def kill(self) -> None:
        """SIGKILL, as a crash would end it (its children end with it: host.follow_parent)."""
        self.below = processes.descendants(self.proc.pid)
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=STOP_S)
        self.log.close()
        assert processes.wait_gone(self.below, 10.0) == []

    def stop(self) -> bool:
        """SIGTERM, then SIGKILL if it has not ended in STOP_S; whether it ended by
        itself (uvicorn ends on the signal it caught, once shut down: status -SIGTERM)."""
        self.below = processes.descendants(self.proc.pid)
        clean = True
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=STOP_S)
            except subprocess.TimeoutExpired:
                clean = False
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=STOP_S)
        self.log.close()
        assert processes.wait_gone(self.below, 10.0) == []
        return clean and self.proc.returncode in (0, -signal.SIGTERM)


def request(url: str, token: str | None = None, method: str = "GET", body: bytes | None = None, timeout: float = 30):
    """(status, parsed JSON or raw bytes) of one request."""
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    req = urllib.request.Request(url, data=body, method=method, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            status, data, kind = r.status, r.read(), r.headers.get("content-type", "")
    except urllib.error.HTTPError as exc:
        status, data, kind = exc.code, exc.read(), exc.headers.get("content-type", "")
    return status, (json.loads(data) if "json" in kind and data else data)


def wait_state(url: str, token: str, job_id: str, states, timeout_s: float = 300.0, at_least: int = 0) -> dict:
    """Poll a job until its state is one of ``states`` (and, with ``at_least``, that
    many design chunks are done); its status."""
    deadline = time.monotonic() + timeout_s
    while True:
        status, body = request(f"{url}/api/sweeps/{job_id}", token)
        assert status == 200, body
        if body["state"] in states and body["chunks_done"] >= at_least:
            return body
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} still {body['state']} after {timeout_s:.0f} s: {body}")
        time.sleep(0.1)


def make_token(root: Path, name: str, admin: bool = False) -> str:
    """A token made by ``pistonnes token add`` (printed once, on stdout)."""
    args = [sys.executable, "-m", "pistonnes", "token", "add", name, "--root", str(root)]
    out = subprocess.run(args + (["--admin"] if admin else []), capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()
