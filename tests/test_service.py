"""The sweep service's API, in process (FastAPI's test client, no socket): a submitted
sweep's status, events and results; bad configs refused with the command line's line;
tokens and owners; no file outside a job's folder; cancel, delete, failures.
The real server processes (restart, load, the command-line client) are in
tests/test_service_server.py, the web page in tests/test_service_web.py."""

from __future__ import annotations

import errno
import io
import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

pytest.importorskip("fastapi", reason="the service extra is not installed (pip install -e '.[service]')")
pytest.importorskip("httpx2", reason="the service extra is not installed (pip install -e '.[service]')")

from fastapi.testclient import TestClient  # noqa: E402

import pistonnes  # noqa: E402
from pistonnes.service.app import create_app  # noqa: E402
from pistonnes.service.tokens import add_token  # noqa: E402
from tests.service_helpers import SMOKE_TEXT, long_sweep, smoke  # noqa: E402
from tests.test_bad_inputs import DEEP_ARRAYS, run_case  # noqa: E402

WAIT_S = 300.0


def wait(client, headers, job_id, states=("succeeded", "failed", "cancelled"), at_least=0) -> dict:
    deadline = time.monotonic() + WAIT_S
    while True:
        body = client.get(f"/api/sweeps/{job_id}", headers=headers).json()
        if body["state"] in states and body["chunks_done"] >= at_least:
            return body
        assert time.monotonic() < deadline, body
        time.sleep(0.05)


class Service:
    """An app over ``root`` in a test client, with tokens for alice, bob and an admin."""

    def __init__(self, root: Path, **options):
        self.app = create_app(root, **options)
        store = self.app.state.service.store
        self.headers = {
            name: {"Authorization": f"Bearer {add_token(store, name, admin=name == 'admin')}"}
            for name in ("alice", "bob", "admin")
        }
        self.client = TestClient(self.app, client=("127.0.0.1", 50000))

    def __enter__(self):
        self.client.__enter__()
        return self

    def __exit__(self, *exc):
        self.client.__exit__(*exc)

    def submit(self, text: str, who: str = "alice", name: str = "smoke.toml"):
        return self.client.post(f"/api/sweeps?name={name}", content=text.encode(), headers=self.headers[who])

    def get(self, path: str, who: str = "alice", **kw):
        return self.client.get(path, headers=self.headers[who], **kw)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One server with two smoke jobs run one after the other (the first, longer, draws its maps),
    and what the Warp modules held after the first; yields (service, first, second, execs)."""
    root = tmp_path_factory.mktemp("service")
    with Service(root) as svc:
        # 60 evaluation cycles: a job of about a second, several event polls (EVENT_POLL_S) long
        first = svc.submit(smoke(maps='[["k_t", "speed_rpm"]]', cycles=60))
        assert first.status_code == 201, first.text
        events = []
        with svc.client.stream("GET", f"/api/sweeps/{first.json()['id']}/events", headers=svc.headers["alice"]) as r:
            assert r.headers["content-type"].startswith("text/event-stream")
            kind = None
            for line in r.iter_lines():
                if line.startswith("event:"):
                    kind = line[6:].strip()
                elif line.startswith("data:"):
                    events.append((kind, json.loads(line[5:])))
        execs = loaded_kernel_modules()
        second = svc.submit(smoke())
        done = wait(svc.client, svc.headers["alice"], second.json()["id"])
        yield svc, first.json(), events, done, execs


def loaded_kernel_modules() -> dict:
    """The Warp executables of the smoke sweep's kernels (2-DOF and 3-DOF) loaded in this
    process, by (model, key): identity tells a module loaded once from one loaded again."""
    from pistonnes.kernels import Tuning, integrator_kernel, wp
    from pistonnes.model.layout import BASELINE, ONE_PENDULUM
    from pistonnes.solver.runner import REALS

    solver = pistonnes.load_config(SMOKE_TEXT).solver
    resolved = Tuning().for_device(False)
    out = {}
    for model in (BASELINE, ONE_PENDULUM):
        module = integrator_kernel(REALS[solver.precision][0], model, False, resolved, solver.predictor).module
        for key, exe in module.execs.items():
            out[(model.name, key)] = exe
    assert wp is not None
    return out


def test_a_submitted_sweep_reports_progress_and_ends_succeeded_with_its_timings(finished):
    svc, first, events, second, _ = finished
    assert first["state"] == "queued" and first["designs_total"] == 36 and len(first["id"]) == 16
    kinds = [k for k, _ in events]
    assert kinds[-1] == "end" and set(kinds[:-1]) == {"progress"}, kinds
    done = [e["designs_done"] for _, e in events]
    assert done == sorted(done), "progress never goes back"
    assert any(e["state"] == "running" and 0 < e["fraction"] < 1 for _, e in events), "progress seen mid-job"
    final = events[-1][1]
    assert final["state"] == "succeeded" and final["designs_done"] == 36 and final["fraction"] == 1.0
    folder = svc.app.state.service.root / "jobs" / first["id"]
    counts = pistonnes.read_sweep(folder).status.value_counts().to_dict()
    assert final["status_counts"] == counts and sum(counts.values()) == 36, "the dataset's own counts"
    status = svc.get(f"/api/sweeps/{first['id']}").json()
    assert status["state"] == "succeeded" and status["eta_s"] == 0.0 and status["error"] is None
    t = status["timings"]
    for key in ("compile_s", "kernels_s", "writing_s", "maps_s", "wall_s", "queued_s"):
        assert t[key] is not None and t[key] >= 0, key
    assert t["wall_s"] >= t["compile_s"] + t["writing_s"] + t["maps_s"] - 1e-6
    assert second["state"] == "succeeded" and second["attempts"] == 1


def test_the_kernels_compile_once_per_server_process(finished):
    """The second job found the first one's Warp modules loaded: the same executables,
    none added, so its compile time is the look-up's (its timings show it)."""
    svc, first, _, second, execs = finished
    assert execs, "the first job loaded the kernels in this process"
    after = loaded_kernel_modules()
    assert set(after) == set(execs)
    assert all(after[k] is execs[k] for k in execs), "no module was loaded again"
    first_compile = svc.get(f"/api/sweeps/{first['id']}").json()["timings"]["compile_s"]
    print(f"compile/load: first job {first_compile:.4f} s, second job {second['timings']['compile_s']:.6f} s")


def test_the_dataset_downloads_as_one_parquet_file_equal_to_the_jobs_folder(finished):
    svc, first, *_ = finished
    folder = svc.app.state.service.root / "jobs" / first["id"]
    r = svc.get(f"/api/sweeps/{first['id']}/designs.parquet")
    assert r.status_code == 200
    table = pq.read_table(io.BytesIO(r.content))
    want = pistonnes.read_sweep(folder)
    got = table.to_pandas()
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    part = next((folder / "designs").iterdir())
    assert table.schema.metadata == pq.read_schema(part).metadata, "units, config, versions kept"
    assert table.schema.field("k_t").metadata == pq.read_schema(part).field("k_t").metadata
    r = svc.get(f"/api/sweeps/{first['id']}/baselines.parquet")
    base = pq.read_table(io.BytesIO(r.content)).to_pandas()
    pd.testing.assert_frame_equal(base, pd.read_parquet(folder / "baselines.parquet"), check_exact=True)


def test_best_lists_ok_significant_designs_best_first(finished):
    svc, first, *_ = finished
    r = svc.get(f"/api/sweeps/{first['id']}/best?metric=dV_severity_top&n=10")
    assert r.status_code == 200, r.text
    best = r.json()
    assert best["metric"] == "severity_top" and best["points"] == ["speed_rpm"]
    rows = best["rows"]
    df = pistonnes.read_sweep(svc.app.state.service.root / "jobs" / first["id"])
    significant = df[(df.status == "ok") & df.dV_severity_top_significant.fillna(False) & (df.dV_severity_top > 0)]
    per_speed = significant.groupby("speed_rpm").size().clip(upper=10).sum()
    assert len(rows) == per_speed > 0, "every significant improvement, at most 10 per speed"
    assert [r["dV"] for r in rows] == sorted((r["dV"] for r in rows), reverse=True)
    for row in rows:
        assert row["dV"] >= 2 * row["se"] > 0
    bad = svc.get(f"/api/sweeps/{first['id']}/best?metric=loudness")
    assert bad.status_code == 422 and bad.json()["detail"].startswith("metric 'loudness': expected one of")
    zero = svc.get(f"/api/sweeps/{first['id']}/best?n=0")
    assert zero.status_code == 422
    assert zero.json()["detail"] == "query parameter n = '0': expected greater than or equal to 1"
    huge = svc.get(f"/api/sweeps/{first['id']}/best?n=99999999999999999999999")  # was an OverflowError, a 500
    assert huge.status_code == 422
    assert (
        huge.json()["detail"] == "query parameter n = '99999999999999999999999': expected less than or equal to 10000"
    )


BAD_QUERIES = [
    (
        "GET",
        "/api/sweeps/x/best?n=99999999999999999999999",
        "query parameter n = '99999999999999999999999'",
        "<= 10000",
    ),
    ("GET", "/api/sweeps/x/best?n=-1", "query parameter n = '-1'", "greater than or equal to 1"),
    ("GET", "/api/sweeps/x/best?n=three", "query parameter n = 'three'", "a valid integer"),
    ("GET", "/api/sweeps/x/best?n=1e400", "query parameter n = '1e400'", "a valid integer"),
    ("GET", "/api/sweeps/x/best?metric=../../x", "query parameter metric = '../../x'", "match pattern"),
    ("GET", "/api/sweeps/x/best?metric=" + "a" * 100, "query parameter metric = 'aaaa", "at most 64 characters"),
    ("POST", "/api/sweeps?name=" + "n" * 2000, "query parameter name = 'nnnn", "at most 1000 characters"),
    ("POST", "/api/sweeps?name=a%0Ab.toml", "query parameter name = 'a\\nb.toml'", "match pattern"),
]


@pytest.mark.parametrize("method, path, start, words", BAD_QUERIES, ids=[q[1][:60] for q in BAD_QUERIES])
def test_a_query_parameter_out_of_its_bounds_is_422_with_one_line(tmp_path, method, path, start, words):
    with Service(tmp_path / "svc") as svc:
        r = svc.client.request(method, path, headers=svc.headers["alice"], content=b"[sweep]\nk_t = [20.0]\n")
        assert r.status_code == 422, r.text
        detail = r.json()["detail"]
        assert detail.startswith(start) and words.replace("<= ", "less than or equal to ") in detail, detail
        assert "\n" not in detail and len(detail) < 200, detail
        assert svc.get("/api/sweeps").json()["sweeps"] == []


def test_every_query_parameter_has_its_schema_on_the_openapi_page(tmp_path):
    """Each route's query parameters are declared (FastAPI's Query), with their bounds."""
    with Service(tmp_path / "svc") as svc:
        spec = svc.client.get("/openapi.json").json()
    query = {
        (path, method, p["name"]): p["schema"]
        for path, methods in spec["paths"].items()
        for method, op in methods.items()
        for p in op.get("parameters", [])
        if p["in"] == "query"
    }
    assert set(query) == {
        ("/api/sweeps", "post", "name"),
        ("/api/sweeps/{job_id}/best", "get", "metric"),
        ("/api/sweeps/{job_id}/best", "get", "n"),
    }
    n = query["/api/sweeps/{job_id}/best", "get", "n"]
    assert (n["type"], n["minimum"], n["maximum"], n["default"]) == ("integer", 1, 10000, 3)
    metric = query["/api/sweeps/{job_id}/best", "get", "metric"]
    assert metric["maxLength"] == 64 and metric["pattern"] == "^[A-Za-z0-9_]+$"
    assert query["/api/sweeps", "post", "name"]["maxLength"] == 1000


def test_maps_are_listed_and_served_and_no_name_reaches_outside_the_job(finished):
    svc, first, *_ = finished
    plots = svc.get(f"/api/sweeps/{first['id']}/plots").json()["plots"]
    assert len(plots) == 1 and plots[0]["name"].startswith("map_k_t-speed_rpm")
    png = svc.get(plots[0]["url"])
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("..%2Fmanifest", "..%2F..%2Fservice.db", "%2Fetc%2Fpasswd", "..", "manifest", "x%00"):
        assert svc.get(f"/api/sweeps/{first['id']}/plots/{name}.png").status_code == 404, name
    assert svc.get(f"/api/sweeps/{first['id']}/plots/../manifest.json").status_code == 404
    assert svc.get("/web/..%2Fstore.py").status_code == 404


def test_tokens_and_owners(finished):
    svc, first, *_ = finished
    job = f"/api/sweeps/{first['id']}"
    assert svc.client.get(job).status_code == 401
    r = svc.client.get(job, headers={"Authorization": "Bearer pst_not-a-token"})
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert svc.client.get("/api/health").status_code == 200, "health needs no token"
    assert svc.get(job, who="bob").status_code == 404, "another owner's job is not there"
    assert svc.get(job + "/designs.parquet", who="bob").status_code == 404
    assert svc.get(job, who="admin").status_code == 200
    assert [j["id"] for j in svc.get("/api/sweeps", who="bob").json()["sweeps"]] == []
    assert len(svc.get("/api/sweeps", who="alice").json()["sweeps"]) == 2
    assert len(svc.get("/api/sweeps", who="admin").json()["sweeps"]) == 2
    from pistonnes.service.tokens import revoke_token

    store = svc.app.state.service.store
    token = add_token(store, "carol")
    assert svc.client.get("/api/sweeps", headers={"Authorization": f"Bearer {token}"}).status_code == 200
    revoke_token(store, "carol")
    assert svc.client.get("/api/sweeps", headers={"Authorization": f"Bearer {token}"}).status_code == 401


def test_metrics_count_jobs_by_state_for_loopback_clients_only(finished):
    svc, *_ = finished
    r = svc.client.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    lines = dict(line.rsplit(" ", 1) for line in r.text.splitlines() if not line.startswith("#"))
    assert lines['pistonnes_jobs{state="succeeded"}'] == "2"
    assert lines["pistonnes_queue_length"] == "0"
    assert lines["pistonnes_designs_integrated"] == "72"
    assert float(lines["pistonnes_designs_per_second"]) == 0.0, "idle"
    remote = TestClient(svc.app, client=("10.1.2.3", 40000))
    assert remote.get("/metrics").status_code == 403


def test_loopback_is_a_loopback_ip_for_a_client_and_localhost_too_for_an_address_to_listen_on():
    """/metrics reads the client's address (an IP address: a name is not loopback);
    serve's warning the address it listens on, where the name localhost is loopback."""
    from pistonnes.service.loopback import is_loopback_address, listens_on_loopback

    assert is_loopback_address("127.0.0.1") and is_loopback_address("127.9.9.9") and is_loopback_address("::1")
    assert not any(is_loopback_address(h) for h in ("localhost", "10.1.2.3", "0.0.0.0", "testclient", ""))
    assert listens_on_loopback("localhost") and listens_on_loopback("127.0.0.1") and listens_on_loopback("::1")
    assert not any(listens_on_loopback(h) for h in ("0.0.0.0", "::", "10.1.2.3", "example.org", ""))


BAD = [
    ("unknown key", "[piston]\nmass = 0.3\n", 422),
    ("arrays nested 400 deep", DEEP_ARRAYS, 422),
    ("integer beyond 32 bits", "[solver]\neval_cycles = 1000000000000000000000000000000\n[sweep]\nk_t = [20.0]\n", 422),
    ("malformed TOML", "[piston\nm_pis = 0.3\n", 422),
    ("sweep axis of an unknown parameter", "[sweep]\nk_zz = [1.0]\n", 422),
    (
        "map of an axis that is not swept",
        "[sweep]\nk_t = [20.0, 40.0]\nc_t = [0.0, 0.01]\n[plots]\nmaps = [['k_t', 'zz']]\n",
        422,
    ),
    (
        "grid over the design limit",
        "[sweep]\nk_t = {start = 1.0, stop = 2.0, num = 5000}\nc_t = {start = 0.0, stop = 1.0, num = 5000}\n",
        422,
    ),
]


@pytest.mark.parametrize("case, text, code", BAD, ids=[b[0] for b in BAD])
def test_an_invalid_config_is_422_with_the_command_lines_line_and_nothing_stored(tmp_path, case, text, code):
    with Service(tmp_path / "svc") as svc:
        r = svc.submit(text, name="bad.toml")
        assert r.status_code == code
        rc, err, _ = run_case(tmp_path, {"bad.toml": text}, ["sweep", "bad.toml"])
        assert rc == 2
        assert r.json()["detail"] == err.strip().removeprefix("pistonnes: error: ")
        assert svc.get("/api/sweeps").json()["sweeps"] == []
        assert not (tmp_path / "svc" / "jobs").exists()


def test_a_sweep_over_the_servers_limit_is_413(tmp_path):
    with Service(tmp_path / "svc", max_designs=30) as svc:
        r = svc.submit(SMOKE_TEXT)
        assert r.status_code == 413
        assert r.json()["detail"] == (
            "smoke.toml: the sweep has 36 designs; this server takes at most 30 a job (pistonnes serve --max-designs): expected a smaller sweep"
        )
        assert svc.get("/api/sweeps").json()["sweeps"] == []


def test_a_trace_outside_the_servers_trace_folder_is_refused(tmp_path):
    text = '[pressure]\nmodel = "trace"\ntrace = "../../etc/passwd"\n[sweep]\nk_t = [20.0]\n'
    with Service(tmp_path / "a") as svc:
        r = svc.submit(text, name="t.toml")
        assert r.status_code == 422 and r.json()["detail"].startswith("t.toml:3: [pressure] trace = '../../etc/passwd'")
        assert "this server reads no trace files" in r.json()["detail"]
    (tmp_path / "traces").mkdir()
    with Service(tmp_path / "b", traces=tmp_path / "traces") as svc:
        r = svc.submit(text, name="t.toml")
        assert r.status_code == 422 and "outside the server's trace folder" in r.json()["detail"]


def test_cancel_a_running_job_a_queued_one_and_delete_them(tmp_path):
    """A running job stops between chunks (SweepCancelled: state cancelled, folder
    resumable); a queued one never starts; neither can be deleted while running."""
    with Service(tmp_path / "svc") as svc:
        running = svc.submit(long_sweep(cycles=20)).json()["id"]
        queued = svc.submit(smoke()).json()["id"]
        wait(svc.client, svc.headers["alice"], running, states=("running",), at_least=0)
        assert svc.client.delete(f"/api/sweeps/{running}", headers=svc.headers["alice"]).status_code == 409
        assert svc.client.post(f"/api/sweeps/{running}/cancel", headers=svc.headers["bob"]).status_code == 404
        r = svc.client.post(f"/api/sweeps/{queued}/cancel", headers=svc.headers["alice"])
        assert r.status_code == 200 and r.json()["state"] == "cancelled"
        r = svc.client.post(f"/api/sweeps/{running}/cancel", headers=svc.headers["alice"])
        assert r.status_code == 200 and r.json()["cancel_requested"]
        end = wait(svc.client, svc.headers["alice"], running)
        assert end["state"] == "cancelled" and end["designs_done"] < end["designs_total"]
        manifest = json.loads((svc.app.state.service.root / "jobs" / running / "manifest.json").read_text())
        assert not manifest["complete"], "left resumable, as a cancelled run_sweep leaves it"
        assert svc.get(f"/api/sweeps/{queued}").json()["attempts"] == 0, "the queued job never started"
        assert svc.get(f"/api/sweeps/{running}/designs.parquet").status_code == 409
        for job in (running, queued):
            assert svc.client.delete(f"/api/sweeps/{job}", headers=svc.headers["alice"]).status_code == 204
            assert svc.get(f"/api/sweeps/{job}").status_code == 404
        assert not (svc.app.state.service.root / "jobs" / running).exists()


def test_a_job_whose_disk_fills_ends_failed_with_its_message_and_the_server_goes_on(tmp_path, monkeypatch):
    from pistonnes.io.dataset import SweepFolder

    real = SweepFolder.write_chunk

    def full(self, index, table, kind="designs"):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(SweepFolder, "write_chunk", full)
    with Service(tmp_path / "full") as svc:
        failed = svc.submit(smoke()).json()["id"]
        end = wait(svc.client, svc.headers["alice"], failed)
        assert end["state"] == "failed"
        assert end["error"].startswith("writing into ") and "No space left on device" in end["error"]
        assert "\n" not in end["error"]
        monkeypatch.setattr(SweepFolder, "write_chunk", real)
        after = svc.submit(smoke()).json()["id"]
        assert wait(svc.client, svc.headers["alice"], after)["state"] == "succeeded", "the server keeps serving"


def test_a_bad_trace_found_when_the_job_runs_fails_it_with_the_command_lines_line(tmp_path):
    traces = tmp_path / "traces"
    traces.mkdir()
    (traces / "p.csv").write_text("speed_rpm,theta_deg,p\n")
    text = smoke().replace("[solver]", '[pressure]\nmodel = "trace"\ntrace = "p.csv"\n\n[solver]')
    with Service(tmp_path / "svc", traces=traces) as svc:
        job = svc.submit(text, name="traced.toml")
        assert job.status_code == 201, job.text
        end = wait(svc.client, svc.headers["alice"], job.json()["id"])
        assert end["state"] == "failed"
        assert (
            end["error"]
            == "[pressure] trace = 'p.csv': the file has no rows; expected one 720 deg cycle per mean speed"
        )
        assert svc.client.get("/api/health").status_code == 200


def test_the_executor_and_its_address_go_to_run_sweep(tmp_path):
    """``--executor ray --address A`` reaches run_sweep as executor='ray',
    executor_options={'address': A} (the Ray executor itself is the registry's)."""
    seen = {}
    ran = threading.Event()

    def fake_run_sweep(cfg, out, **kw):
        seen.update(kw)
        ran.set()
        raise pistonnes.ExecutorError("executor = 'ray': stand-in")

    with Service(
        tmp_path / "svc", executor="ray", executor_options={"address": "ray://h:10001"}, run_sweep=fake_run_sweep
    ) as svc:
        job = svc.submit(smoke()).json()["id"]
        end = wait(svc.client, svc.headers["alice"], job)
    assert ran.is_set() and seen["executor"] == "ray" and seen["executor_options"] == {"address": "ray://h:10001"}
    assert seen["resume"] is True and seen["cancel"] is not None
    assert end["state"] == "failed" and end["error"] == "executor = 'ray': stand-in"


def test_a_job_whose_cluster_is_lost_fails_with_what_its_client_can_do(tmp_path):
    """Every Ray actor lost (WorkersLost): the job fails with the executor's reason and
    what a client of the service can do (submit again), not the library's resume=True,
    which a client cannot pass; the server takes the next job."""

    def lost(cfg, out, **kw):
        raise pistonnes.WorkersLost("ray", "every Ray actor was lost (2 of 2, restarts used up)")

    with Service(tmp_path / "svc", executor="ray", run_sweep=lost) as svc:
        first, second = (svc.submit(smoke()).json()["id"] for _ in range(2))
        ends = [wait(svc.client, svc.headers["alice"], job) for job in (first, second)]
    for end in ends:
        assert end["state"] == "failed"
        assert end["error"] == (
            "executor 'ray': every Ray actor was lost (2 of 2, restarts used up); the job failed: "
            "expected live workers, then the config submitted again (a new job, from the start)"
        )


def test_importing_the_app_loads_neither_warp_nor_matplotlib():
    code = (
        "import sys; import pistonnes.service.app, pistonnes.cli.main; pistonnes.cli.main.build_parser();"
        "print(sorted(m for m in ('warp', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_a_body_over_a_megabyte_is_413_with_the_command_lines_line(tmp_path):
    text = "# " + "x" * (1 << 20) + "\n"
    with Service(tmp_path / "svc") as svc:
        r = svc.submit(text)
        assert r.status_code == 413 and r.json()["detail"].startswith("the config is 1,048,579 bytes; expected at most")
        assert svc.get("/api/sweeps").json()["sweeps"] == []
    rc, err, _ = run_case(tmp_path, {"big.toml": text}, ["submit", "big.toml"])
    assert rc == 2 and r.json()["detail"] == err.strip().removeprefix("pistonnes: error: ")


def test_at_start_up_a_job_a_dead_server_left_running_goes_back_to_its_place_in_the_queue(tmp_path):
    """Or ends cancelled, if its cancel had been asked for; queued and finished jobs stay."""
    from pistonnes.service.store import Store

    store = Store(tmp_path)
    for job_id in ("a-running", "b-cancelling", "c-queued", "d-done"):
        store.add_job(job_id, "alice", "x.toml", "", 36)
    assert store.take_next().id == "a-running"
    assert store.take_next().id == "b-cancelling"
    assert store.request_cancel("b-cancelling") == "running"
    store.finish("d-done", "succeeded")
    assert sorted(store.recover()) == ["a-running", "b-cancelling"]
    states = {j.id: j.state for j in store.jobs()}
    assert states == {"a-running": "queued", "b-cancelling": "cancelled", "c-queued": "queued", "d-done": "succeeded"}
    again = store.take_next()
    assert again.id == "a-running" and again.attempts == 2, "first in first out: it was submitted first"


def test_sixteen_first_downloads_at_once_all_get_the_same_whole_export(tmp_path):
    """Each first download writes the export under a temporary name of its own, then
    renames it into place: none fails, none reads a file another is still writing."""
    import numpy as np
    import pyarrow as pa

    from pistonnes.service.results import export_designs

    folder, cache = tmp_path / "job", tmp_path / "cache"
    (folder / "designs").mkdir(parents=True)
    rng = np.random.default_rng(0)
    chunks = {}
    for part in range(4):  # 4 x 100,000 rows: a write long enough for the threads to overlap
        ids = np.arange(part, 400_000, 4)
        table = pa.table({"design_id": ids, "x": rng.random(ids.size), "y": rng.random(ids.size)})
        pq.write_table(table, folder / "designs" / f"part-{part}.parquet")
        chunks[str(part)] = {"files": [f"part-{part}.parquet"]}
    (folder / "manifest.json").write_text(json.dumps({"chunks": chunks}))
    barrier = threading.Barrier(16)
    results: list = [None] * 16

    def download(i: int) -> None:
        barrier.wait()
        try:
            path = export_designs(folder, cache)
            results[i] = path.read_bytes()
        except Exception as exc:  # noqa: BLE001 (the test reports it)
            results[i] = exc

    threads = [threading.Thread(target=download, args=(i,)) for i in range(16)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not [r for r in results if not isinstance(r, bytes)], results
    table = pq.read_table(io.BytesIO(results[0]))
    assert table.column("design_id").to_pylist() == list(range(400_000))
    for body in results[1:]:
        assert pq.read_table(io.BytesIO(body)).equals(table)
    assert sorted(p.name for p in cache.iterdir()) == ["designs.parquet"], "no temporary file left"
