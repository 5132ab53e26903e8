"""A client of the sweep service, on the standard library alone (``urllib``): what
``pistonnes submit``, ``jobs`` and ``fetch`` use, and a Python caller may too.

    client = Client("http://127.0.0.1:8765", token)
    job = client.submit(Path("configs/smoke.toml").read_text(), name="smoke.toml")
    for status in client.events(job["id"]):   # server-sent events until the job ends
        print(status["designs_done"], "/", status["designs_total"])
    client.fetch(job["id"], Path("results/smoke-from-server"))

Every refusal is a ``ServiceError`` carrying the server's one-line ``detail`` and the
HTTP status; a server that cannot be reached is one too (status 0).
"""

from __future__ import annotations

import json
import os
import shutil
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path

from pistonnes.errors import ServiceError

TIMEOUT_S = 30.0


class Client:
    """Requests to the service at ``server`` (http://host:port) with bearer ``token``."""

    def __init__(self, server: str, token: str | None, timeout_s: float = TIMEOUT_S):
        self.server = server.rstrip("/")
        self.token = token
        self.timeout_s = timeout_s

    def _open(self, method: str, path: str, body: bytes | None = None, content_type: str | None = None, timeout=None):
        headers = {"Accept": "application/json"}
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        if content_type:
            headers["Content-Type"] = content_type
        req = urllib.request.Request(self.server + path, data=body, method=method, headers=headers)
        try:
            return urllib.request.urlopen(req, timeout=timeout or self.timeout_s)
        except urllib.error.HTTPError as exc:
            raise ServiceError(_detail(exc), exc.code) from None
        except (urllib.error.URLError, OSError) as exc:
            reason = getattr(exc, "reason", exc)
            reason = getattr(reason, "strerror", None) or str(reason)
            raise ServiceError(
                f"--server {self.server!r}: cannot connect ({reason}); expected a running pistonnes serve"
            ) from None

    def _json(self, method: str, path: str, body: bytes | None = None, content_type: str | None = None):
        with self._open(method, path, body, content_type) as resp:
            data = resp.read()
        return json.loads(data) if data else None

    # ---------------------------------------------------------------- calls
    def health(self) -> dict:
        return self._json("GET", "/api/health")

    def submit(self, toml_text: str, name: str = "config.toml") -> dict:
        """Queue a sweep; returns its status (``id``, ``state``, ``designs_total``, ...)."""
        query = urllib.parse.urlencode({"name": name})
        return self._json("POST", f"/api/sweeps?{query}", toml_text.encode(), "application/toml")

    def jobs(self) -> list[dict]:
        return self._json("GET", "/api/sweeps")["sweeps"]

    def status(self, job_id: str) -> dict:
        return self._json("GET", f"/api/sweeps/{_quoted(job_id)}")

    def cancel(self, job_id: str) -> dict:
        return self._json("POST", f"/api/sweeps/{_quoted(job_id)}/cancel")

    def delete(self, job_id: str) -> None:
        self._json("DELETE", f"/api/sweeps/{_quoted(job_id)}")

    def best(self, job_id: str, metric: str = "severity_top", n: int = 3) -> dict:
        query = urllib.parse.urlencode({"metric": metric, "n": n})
        return self._json("GET", f"/api/sweeps/{_quoted(job_id)}/best?{query}")

    def events(self, job_id: str, timeout_s: float = 3600.0) -> Iterator[dict]:
        """The job's status at each change, read from its server-sent events, until it
        ends (the last one is its final status)."""
        with self._open("GET", f"/api/sweeps/{_quoted(job_id)}/events", timeout=timeout_s) as resp:
            data = []
            for raw in resp:
                line = raw.decode().rstrip("\r\n")
                if line.startswith("data:"):
                    data.append(line[5:].strip())
                elif not line and data:
                    yield json.loads("\n".join(data))
                    data = []

    def download(self, path: str, dest: Path) -> Path:
        """GET ``path`` into the file ``dest`` (written beside it, then moved in place)."""
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(f".{dest.name}.part")
        with self._open("GET", path, timeout=max(self.timeout_s, 600.0)) as resp, open(tmp, "wb") as f:
            shutil.copyfileobj(resp, f)
        os.replace(tmp, dest)
        return dest

    def fetch(self, job_id: str, out: Path) -> list[Path]:
        """A finished job's results into ``out``: ``designs.parquet`` (the whole dataset,
        one file), ``baselines.parquet`` and ``plots/*.png``; returns the files."""
        job = _quoted(job_id)
        files = [
            self.download(f"/api/sweeps/{job}/designs.parquet", out / "designs.parquet"),
            self.download(f"/api/sweeps/{job}/baselines.parquet", out / "baselines.parquet"),
        ]
        for plot in self._json("GET", f"/api/sweeps/{job}/plots")["plots"]:
            files.append(self.download(plot["url"], out / "plots" / f"{plot['name']}.png"))
        return files


def _quoted(job_id: str) -> str:
    return urllib.parse.quote(job_id, safe="")


def _detail(exc: urllib.error.HTTPError) -> str:
    try:
        body = json.loads(exc.read() or b"{}")
    except ValueError:
        return f"HTTP {exc.code} {exc.reason or ''}".strip()
    detail = body.get("detail") if isinstance(body, dict) else None
    return detail if isinstance(detail, str) else f"HTTP {exc.code} {exc.reason or ''}".strip()
