"""The 1 MiB limit on a submitted config is enforced while the body is read, on a real
``pistonnes serve`` (127.0.0.1, a free port, stopped by its pid): a declared
Content-Length over it is refused before a byte of the body is sent, a chunked upload
of several MB is cut off with 413 once it passes the limit, the server having read no
more than the limit and about one chunk (its own count, in the 413's line)."""

from __future__ import annotations

import json
import re
import select
import socket
import sys
import time

import pytest

pytest.importorskip("fastapi", reason="the service extra is not installed (pip install -e '.[service]')")
pytest.importorskip("uvicorn", reason="the service extra is not installed (pip install -e '.[service]')")
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads processes from /proc")

from pistonnes.service.jobs import MAX_CONFIG_BYTES  # noqa: E402
from tests.service_helpers import Server, make_token, request  # noqa: E402

CHUNK = 64 * 1024  # what the client sends at a time
ANSWER_S = 20.0  # for the 413 to come back on a busy machine


def head(port: int, token: str, length: str) -> bytes:
    framing = f"Content-Length: {length}" if length else "Transfer-Encoding: chunked"
    return (
        f"POST /api/sweeps?name=big.toml HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n"
        f"Authorization: Bearer {token}\r\nContent-Type: application/toml\r\n{framing}\r\n\r\n"
    ).encode()


def answer(sock: socket.socket) -> tuple[int, dict]:
    """The status and JSON body of the response on ``sock`` (read until it is whole)."""
    data = b""
    deadline = time.monotonic() + ANSWER_S
    while time.monotonic() < deadline:
        top, sep, body = data.partition(b"\r\n\r\n")
        length = re.search(rb"(?i)content-length: *(\d+)", top)
        if sep and length and len(body) >= int(length.group(1)):
            return int(top.split()[1]), json.loads(body[: int(length.group(1))])
        more = sock.recv(65536)
        if not more:
            break
        data += more
    raise AssertionError(f"no whole response in {ANSWER_S:.0f} s: {data[:300]!r}")


def send_chunked(sock: socket.socket, total: int) -> int:
    """Send ``total`` bytes of TOML comment as CHUNK-sized chunks, stopping as soon as
    the server answers (or closes); the bytes sent."""
    sent = 0
    line = b"# " + b"x" * (CHUNK - 3) + b"\n"
    while sent < total:
        if select.select([sock], [], [], 0.005)[0]:
            break  # the server answered
        try:
            sock.sendall(b"%x\r\n%s\r\n" % (len(line), line))
        except (BrokenPipeError, ConnectionResetError):
            break
        sent += len(line)
    return sent


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    root = tmp_path_factory.mktemp("body") / "service"
    token = make_token(root, "alice")
    srv = Server(root)
    try:
        yield srv, token
    finally:
        srv.stop()


def test_a_declared_content_length_over_the_limit_is_413_before_the_body(server):
    srv, token = server
    with socket.create_connection(("127.0.0.1", srv.port), timeout=ANSWER_S) as sock:
        sock.sendall(head(srv.port, token, "500000000"))  # 500 MB announced, not a byte of it sent
        status, body = answer(sock)
    assert status == 413
    assert body["detail"] == f"the config is 500,000,000 bytes; expected at most {MAX_CONFIG_BYTES:,} (a TOML config)"
    assert request(f"{srv.url}/api/sweeps", token)[1]["sweeps"] == []


def test_a_chunked_body_of_megabytes_is_cut_off_at_the_limit(server):
    srv, token = server
    total = 8 << 20  # 8 MiB offered
    with socket.create_connection(("127.0.0.1", srv.port), timeout=ANSWER_S) as sock:
        sock.sendall(head(srv.port, token, ""))
        sent = send_chunked(sock, total)
        status, body = answer(sock)
    assert status == 413, body
    found = re.fullmatch(
        rf"the config is over {MAX_CONFIG_BYTES:,} bytes \(([\d,]+) read when it was cut off\); expected at most {MAX_CONFIG_BYTES:,} \(a TOML config\)",
        body["detail"],
    )
    assert found, body["detail"]
    read = int(found.group(1).replace(",", ""))
    assert MAX_CONFIG_BYTES < read <= MAX_CONFIG_BYTES + CHUNK, "the limit and at most one chunk read"
    assert sent < total, "cut off before the client had sent it all"
    assert request(f"{srv.url}/api/health")[0] == 200
    assert request(f"{srv.url}/api/sweeps", token)[1]["sweeps"] == []
