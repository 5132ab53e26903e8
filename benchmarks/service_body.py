"""The server's memory when a client tries to send a 500 MB config: the peak resident
set (VmHWM of /proc/PID/status) of ``pistonnes serve`` before and after a chunked
upload of ``--mb`` MB (cut off by the server at its 1 MiB limit) and a request that
declares a 500 MB Content-Length.

    python -m benchmarks.service_body [--mb 500]

It starts ``pistonnes serve`` on 127.0.0.1 at a free port over a temporary folder and
stops it by its process id. Loopback only; Linux (reads /proc).
"""

from __future__ import annotations

import argparse
import socket
import tempfile
import time
from pathlib import Path


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmHWM for process {pid}")


def attempt(port: int, token: str, total: int) -> tuple[float, int, bytes]:
    """Offer ``total`` bytes chunked (sent until the server answers or closes); the
    seconds it took, the bytes sent and the response's first line."""
    from tests.test_service_body import answer, head, send_chunked

    t0 = time.perf_counter()
    with socket.create_connection(("127.0.0.1", port), timeout=60) as sock:
        sock.sendall(head(port, token, "" if total else "500000000"))
        sent = send_chunked(sock, total) if total else 0
        status, body = answer(sock)
    return time.perf_counter() - t0, sent, f"{status} {body['detail']}".encode()


def main() -> None:
    from tests.service_helpers import Server, make_token

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mb", type=int, default=500, help="size of the chunked upload offered [MB]")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "service"
        token = make_token(root, "body")
        server = Server(root)
        try:
            before = peak_rss_mb(server.proc.pid)
            print(f"server peak RSS after start: {before:.1f} MB")
            for label, total in ((f"chunked {args.mb} MB", args.mb * 1_000_000), ("Content-Length 500 MB", 0)):
                took, sent, line = attempt(server.port, token, total)
                print(f"{label}: {line.decode()}")
                print(f"  {took:.3f} s, {sent:,} bytes sent; server peak RSS now {peak_rss_mb(server.proc.pid):.1f} MB")
        finally:
            server.stop()


if __name__ == "__main__":
    main()
