"""Faults reported: a worker process killed mid-sweep (the processes executor starts its
pool anew and sends the chunks it held again) is counted, and the counts appear in the
sweep's summary, the manifest, the dataset's metadata, the service job's record and on
its page; a sweep without a fault records zeros and prints no faults line. The Ray
executor's actors lost are checked the same way on its cluster (tests/test_ray_executor.py)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest

import pistonnes
from pistonnes.cli.sweep_text import faults_text, sweep_summary
from pistonnes.io.parquet import read_metadata
from pistonnes.kernels import Tuning
from pistonnes.sweep.executors import NO_FAULTS, create_executor

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "configs" / "smoke.toml"
APP_JS = ROOT / "pistonnes" / "service" / "web" / "app.js"
CHUNK = 5  # 36 designs in 8 chunks: chunks in flight when the worker dies


def dataset(out: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    base = pd.read_parquet(out / "baselines.parquet").sort_values("op_id").reset_index(drop=True)
    return pistonnes.read_sweep(out), base


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The smoke sweep on the default executor, no fault: (folder, result)."""
    out = tmp_path_factory.mktemp("reference") / "out"
    return out, pistonnes.run_sweep(SMOKE, out, device="cpu", chunk_size=CHUNK, workers=1)


def sweep_killing_a_worker(cfg, out, killed: list, **kw):
    """run_sweep on 2 worker processes, one of them SIGKILLed once the first design chunk
    is written (the service's run_sweep, stood in for; ``killed`` gets its pid)."""
    executor = create_executor(
        "processes", devices=["cpu"], workers=2, capacity=CHUNK * 2, precision="float64", tuning=Tuning()
    )
    progress = kw.pop("progress", None)

    def kill_once(p) -> None:
        if progress is not None:
            progress(p)
        if p.phase == "designs" and p.chunks_done >= 1 and not killed:
            pid = executor.worker_pids()[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    kw.pop("executor", None), kw.pop("executor_options", None)
    try:
        return pistonnes.run_sweep(
            cfg, out, executor=executor, progress=kill_once, device="cpu", chunk_size=CHUNK, **kw
        )
    finally:
        executor.close()


def assert_lost_one_worker(faults: dict) -> None:
    assert faults["reruns"] >= 1 and faults["actors_lost"] == 1, faults
    assert faults["nodes_lost"] == 0 and faults["lost_nodes"] == [] and len(faults["lost_actors"]) == 1


def test_a_killed_worker_is_counted_in_the_summary_the_manifest_and_the_metadata(reference, tmp_path):
    out, killed = tmp_path / "out", []
    result = sweep_killing_a_worker(SMOKE, out, killed)
    assert len(killed) == 1 and result.chunks_run == 8
    assert_lost_one_worker(result.faults)
    # the chunks sent again gave the same values: the dataset is the uninterrupted one
    for got, want in zip(dataset(out), dataset(reference[0]), strict=True):
        pd.testing.assert_frame_equal(got, want, check_exact=True)
    line = [s for s in sweep_summary(result).splitlines() if s.startswith("  faults:")]
    assert line == [f"  faults:  {faults_text(result.faults)}; the dataset is as without them"]
    assert f"{result.faults['reruns']} chunk" in line[0] and "1 actor lost (a worker process of pool 1" in line[0]
    assert "0 nodes lost" in line[0]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["executor_faults"] == result.faults
    assert pistonnes.read_sweep(out).attrs["metadata"]["executor_faults"] == result.faults
    # each file records the faults before it was written: the baselines none, the last part all
    assert read_metadata(out / "baselines.parquet")["executor_faults"] == NO_FAULTS
    parts = sorted((out / "designs").glob("*.parquet"))
    assert read_metadata(parts[-1])["executor_faults"] == result.faults


def test_a_sweep_without_faults_records_zeros_and_prints_no_faults_line(reference):
    out, result = reference
    assert result.faults == NO_FAULTS
    assert faults_text(result.faults) is None
    assert "faults" not in sweep_summary(result)
    assert json.loads((out / "manifest.json").read_text())["executor_faults"] == NO_FAULTS
    assert pistonnes.read_sweep(out).attrs["metadata"]["executor_faults"] == NO_FAULTS


def test_a_jobs_record_gives_its_faults_and_its_export_the_totals(tmp_path):
    """A service job whose worker was killed: GET /api/sweeps/{id} gives the executor's
    counts, and the dataset downloaded as one file carries them in its metadata."""
    pytest.importorskip("fastapi", reason="the service extra is not installed (pip install -e '.[service]')")
    from tests.service_helpers import smoke
    from tests.test_service import Service, wait

    killed, results = [], []

    def faulty(cfg, out, **kw):
        results.append(sweep_killing_a_worker(cfg, out, killed, **kw))
        return results[-1]

    with Service(tmp_path / "svc", run_sweep=faulty) as svc:
        job = svc.submit(smoke()).json()["id"]
        end = wait(svc.client, svc.headers["alice"], job)
        assert end["state"] == "succeeded", end
        export = svc.get(f"/api/sweeps/{job}/designs.parquet")
        assert export.status_code == 200
    assert_lost_one_worker(end["faults"])
    assert end["faults"] == results[0].faults
    (tmp_path / "designs.parquet").write_bytes(export.content)
    meta = pq.read_schema(tmp_path / "designs.parquet").metadata
    assert json.loads(meta[b"pistonnes.executor_faults"]) == results[0].faults


@pytest.mark.skipif(shutil.which("node") is None, reason="node is not installed (the page's function is run in it)")
def test_the_page_words_a_jobs_faults_as_the_summary_does():
    """app.js's faultsText (shown under the job's summary) run in node: the summary's
    words for faults, nothing for none."""
    faults = {**NO_FAULTS, "reruns": 2, "actors_lost": 1, "lost_actors": ["actor 1 (pid 7 on node ab12)"]}
    faults.update(nodes_lost=1, lost_nodes=["ab12"])
    source = APP_JS.read_text()
    start = source.index("function faultsText")
    end = source.index("\n}\n", start) + 3
    script = source[start:end] + (
        f"console.log(JSON.stringify([faultsText({json.dumps(faults)}), faultsText({json.dumps(NO_FAULTS)}),"
        " faultsText({})]));"
    )
    out = subprocess.run(["node", "-e", script], capture_output=True, text=True, timeout=30, check=True)
    shown, none, empty = json.loads(out.stdout)
    assert shown == f"faults: {faults_text(faults)}; the dataset is as without them"
    assert none == "" and empty == ""


def test_a_database_made_before_the_faults_column_gets_it(tmp_path):
    """A service database from before ``faults``: opened, its jobs read with {} and a
    finished job's faults kept."""
    import sqlite3

    from pistonnes.service.store import DATABASE, SCHEMA, Store

    old = SCHEMA.replace("    finished_at REAL,\n    faults TEXT NOT NULL DEFAULT '{}'\n", "    finished_at REAL\n")
    assert old != SCHEMA
    tmp_path.mkdir(exist_ok=True)
    with sqlite3.connect(tmp_path / DATABASE) as db:
        db.executescript(old)
        db.execute(
            "INSERT INTO jobs (id, owner, name, config, state, designs_total, created_at)"
            " VALUES ('old', 'alice', 'a.toml', '', 'succeeded', 1, 0.0)"
        )
    store = Store(tmp_path)
    assert store.job("old").faults == {}
    store.finish("old", "succeeded", faults={**NO_FAULTS, "reruns": 1})
    assert store.job("old").faults["reruns"] == 1
