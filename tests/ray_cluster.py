"""A Ray test cluster on loopback only, started and stopped by process id.

Ray 2.61 turns ``--node-ip-address=127.0.0.1`` into the machine's outward address when it
can find one, and its servers then listen on every interface. So the cluster runs in a
network namespace of its own (made with unshare(2), as root), where the loopback device
is the only one: there Ray's node address is 127.0.0.1 and nothing it starts can be
reached from, or reach, anything else. The head (``ray start --head --block``) and each
further node (``ray start --address=127.0.0.1:PORT --block``) are children of this
process in sessions of their own; drivers run in the namespace too (``run``). Ray's files
go to a temporary folder, its token (Ray's token authentication is on by default) to a
file there.

``stop`` ends the ``ray start`` processes by pid (SIGTERM: each ends the daemons it
started), then every process still in the namespace, found by pid (raylets, GCS, actor
workers, drivers), with SIGKILL, and says which, if any, outlived that.
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import secrets
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tests import processes

CLONE_NEWNET = 0x40000000  # linux/sched.h
SIOCGIFFLAGS, SIOCSIFFLAGS, IFF_UP = 0x8913, 0x8914, 0x1  # linux/sockios.h, linux/if.h
GCS_PORT = 6379  # inside the namespace: no other process can hold it
START_S = 120.0  # for a node to report it started, on a busy 2-core machine
STOP_S = 30.0  # for the nodes to end after SIGTERM
RAY = Path(sys.executable).with_name("ray")  # the ray command beside this Python, else on PATH
if not RAY.exists():
    RAY = Path(shutil.which("ray") or "ray")


def _libc():
    return ctypes.CDLL(None, use_errno=True)


def _loopback_up() -> None:
    """Bring up ``lo`` in this process's (new) network namespace."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        flags = struct.unpack("16sh", fcntl.ioctl(s, SIOCGIFFLAGS, struct.pack("16sh", b"lo", 0)))[1]
        fcntl.ioctl(s, SIOCSIFFLAGS, struct.pack("16sh", b"lo", flags | IFF_UP))


def _new_namespace() -> None:  # preexec_fn: runs in the child, before exec
    if _libc().unshare(CLONE_NEWNET) != 0:
        os._exit(97)
    _loopback_up()


def namespaces_available() -> str:
    """'' where this process may make a network namespace, else why not."""
    if not sys.platform.startswith("linux"):
        return "network namespaces are Linux's"
    probe = subprocess.run([sys.executable, "-c", "pass"], preexec_fn=_new_namespace, capture_output=True)
    return "" if probe.returncode == 0 else "unshare(CLONE_NEWNET) is not permitted here (root is needed)"


def run_isolated(
    args: list[str], timeout_s: float, env: dict | None = None, cwd=None, netns: bool = True
) -> subprocess.CompletedProcess:
    """Run a command in a network namespace of its own, loopback only (a driver that
    starts its own Ray instance), bounded in time; ``netns`` False: as it is (on a
    machine that nothing can reach, where no namespace may be made)."""
    preexec = _new_namespace if netns else None
    return subprocess.run(args, cwd=cwd, env=env, preexec_fn=preexec, capture_output=True, text=True, timeout=timeout_s)


class LoopbackCluster:
    """``nodes`` Ray nodes of ``cpus`` CPUs (and ``gpus`` GPUs) each, in a network
    namespace of their own."""

    def __init__(
        self, nodes: int = 2, cpus: int = 1, object_store_bytes: int = 200_000_000, gpus: int = 0, netns: bool = True
    ):
        self.n_nodes, self.cpus, self.store, self.gpus = nodes, cpus, object_store_bytes, gpus
        self.netns_wanted = netns  # False: no namespace (a machine nothing can reach; benchmarks only)
        self.tmp = Path(tempfile.mkdtemp(prefix="pn-ray-"))  # short: Ray's socket paths must fit 107 bytes
        self.token = self.tmp / "token"
        self.token.write_text(secrets.token_hex(32))
        self.token.chmod(0o600)
        self.address = f"127.0.0.1:{GCS_PORT}"
        self.starters: list[subprocess.Popen] = []
        self.netns = ""
        self._logs: list = []

    @property
    def env(self) -> dict:
        env = dict(os.environ, RAY_AUTH_TOKEN_PATH=str(self.token), RAY_USAGE_STATS_ENABLED="0")
        env.pop("RAY_ADDRESS", None)
        env["PATH"] = f"{RAY.parent}{os.pathsep}{env.get('PATH', '')}"
        return env

    def _enter(self):
        if not self.netns_wanted:
            return None
        head = self.starters[0].pid

        def enter():  # preexec_fn: join the head's namespace
            fd = os.open(f"/proc/{head}/ns/net", os.O_RDONLY)
            if _libc().setns(fd, CLONE_NEWNET) != 0:
                os._exit(98)
            os.close(fd)

        return enter

    def _ray_start(self, args: list[str], preexec) -> None:
        log = open(self.tmp / f"node{len(self.starters)}.log", "w+")
        self._logs.append(log)
        common = [
            f"--num-cpus={self.cpus}",
            f"--num-gpus={self.gpus}",
            f"--object-store-memory={self.store}",
            "--block",
        ]
        proc = subprocess.Popen(
            [str(RAY), "start", *args, *common, "--disable-usage-stats"],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=self.env,
            preexec_fn=preexec,
            start_new_session=True,
        )
        self.starters.append(proc)
        deadline = time.monotonic() + START_S
        while "Ray runtime started" not in Path(log.name).read_text():
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"ray start {' '.join(args)} did not start: {Path(log.name).read_text()[-2000:]}")
            time.sleep(0.1)

    def start(self) -> LoopbackCluster:
        head = [
            "--head",
            "--node-ip-address=127.0.0.1",
            f"--port={GCS_PORT}",
            "--include-dashboard=false",
            f"--temp-dir={self.tmp / 'ray'}",
        ]
        self._ray_start(head, _new_namespace if self.netns_wanted else None)
        if self.netns_wanted:
            self.netns = os.readlink(f"/proc/{self.starters[0].pid}/ns/net")
        for _ in range(self.n_nodes - 1):
            self._ray_start([f"--address={self.address}", "--node-ip-address=127.0.0.1"], self._enter())
        return self

    def run(self, args: list[str], timeout_s: float, env: dict | None = None, cwd=None) -> subprocess.CompletedProcess:
        """Run a command in the cluster's namespace (a driver), bounded in time."""
        return subprocess.run(
            args,
            cwd=cwd,
            env={**self.env, **(env or {})},
            preexec_fn=self._enter(),
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )

    def popen(self, args: list[str], env: dict | None = None, cwd=None) -> subprocess.Popen:
        """Start a command in the cluster's namespace, in a session of its own (so that a
        signal reaches it alone); the caller ends it."""
        return subprocess.Popen(
            args,
            cwd=cwd,
            env={**self.env, **(env or {})},
            preexec_fn=self._enter(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )

    def inside(self) -> list[processes.Proc]:
        """Every living process in the cluster's network namespace."""
        found = []
        for p in processes.every():
            try:
                if p.state != "Z" and os.readlink(f"/proc/{p.pid}/ns/net") == self.netns:
                    found.append(p)
            except OSError:
                continue
        return found

    def stop(self) -> list[processes.Proc]:
        """End the cluster by pid; returns the processes that outlived SIGKILL (none)."""
        everything = self.inside() if self.netns else []
        for proc in reversed(self.starters):
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.starters:
            try:
                proc.wait(timeout=STOP_S)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        left = processes.wait_gone(everything, 5.0)
        for p in left + (self.inside() if self.netns else []):
            if processes.alive(p):
                os.kill(p.pid, signal.SIGKILL)
        left = processes.wait_gone(everything + (self.inside() if self.netns else []), 10.0)
        for log in self._logs:
            log.close()
        shutil.rmtree(self.tmp, ignore_errors=True)
        return left
