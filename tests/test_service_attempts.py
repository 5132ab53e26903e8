"""Each attempt of a service job keeps its own times (issue 30 item 4): the store's
``attempts`` rows (a stop, a crash, the end), a database of an older server migrated on
open, and ``attempt_times`` in the job's JSON after a stop that did not wait for a chunk."""

from __future__ import annotations

import sqlite3
import threading
import time
from types import SimpleNamespace

import pytest

pytest.importorskip("fastapi", reason="the service extra is not installed (pip install -e '.[service]')")
pytest.importorskip("httpx2", reason="the service extra is not installed (pip install -e '.[service]')")

import pistonnes  # noqa: E402
from pistonnes.service.store import Store  # noqa: E402
from tests.service_helpers import smoke  # noqa: E402
from tests.test_service import Service, wait  # noqa: E402


@pytest.fixture
def clock(monkeypatch):
    """The store's clock, set by the test [s]."""
    now = SimpleNamespace(t=1000.0)
    monkeypatch.setattr("pistonnes.service.store.time", SimpleNamespace(time=lambda: now.t))
    return now


def test_each_attempt_keeps_its_wait_and_run_and_a_later_one_overwrites_none(tmp_path, clock):
    store = Store(tmp_path)
    store.add_job("j", "alice", "x.toml", "", 36)
    clock.t = 1000.5
    store.take_next()
    clock.t = 1010.0
    store.requeue("j")  # a server stopped: back in the queue
    clock.t = 1100.0  # down for 90 s
    store.take_next()
    clock.t = 1130.0
    store.finish("j", "succeeded")
    first, second = store.job("j").tries
    assert (first.n, first.outcome, first.queued_s, first.run_s) == (1, "requeued", 0.5, 9.5)
    assert (second.n, second.outcome, second.queued_s, second.run_s) == (2, "succeeded", 90.0, 30.0)
    assert store.job("j").attempts == 2 and [j.tries for j in store.jobs()] == [(first, second)]


def test_a_late_stop_of_an_attempt_gone_by_leaves_the_running_one(tmp_path, clock):
    store = Store(tmp_path)
    store.add_job("j", "alice", "x.toml", "", 36)
    store.take_next()
    store.requeue("j", 1)
    store.take_next()
    store.requeue("j", 1)  # attempt 1's thread, late: attempt 2 runs on
    assert store.job("j").state == "running" and [a.outcome for a in store.attempts("j")] == ["requeued", None]
    store.requeue("j", 2)
    assert store.job("j").state == "queued" and [a.outcome for a in store.attempts("j")] == ["requeued", "requeued"]


def test_an_attempt_a_dead_server_cut_short_is_lost_and_the_next_waits_from_the_restart(tmp_path, clock):
    store = Store(tmp_path)
    store.add_job("j", "alice", "x.toml", "", 36)
    store.take_next()
    clock.t = 1200.0  # the server died meanwhile; this is the next start
    assert store.recover() == ["j"]
    clock.t = 1201.0
    store.take_next()
    lost, resumed = store.attempts("j")
    assert (lost.outcome, lost.ended_at, lost.run_s) == ("lost", None, None), "its end is not known"
    assert (resumed.queued_at, resumed.queued_s, resumed.outcome) == (1200.0, 1.0, None)


def test_a_database_an_older_server_made_is_migrated_on_open(tmp_path):
    """The jobs table without queued_at and no attempts table (the schema before): opened,
    its jobs are read (no attempt rows) and the next attempt is recorded."""
    Store(tmp_path)
    db = sqlite3.connect(tmp_path / "service.db")
    db.executescript(
        "DROP TABLE attempts; ALTER TABLE jobs DROP COLUMN queued_at;"
        "INSERT INTO jobs (id, owner, name, config, state, designs_total, attempts, created_at, started_at, finished_at)"
        " VALUES ('old', 'alice', 'x.toml', '', 'succeeded', 36, 1, 1.0, 2.0, 3.0),"
        " ('waiting', 'alice', 'y.toml', '', 'queued', 36, 0, 5.0, NULL, NULL);"
    )
    db.close()
    store = Store(tmp_path)
    assert [(j.id, j.state, j.tries) for j in store.jobs()] == [("old", "succeeded", ()), ("waiting", "queued", ())]
    taken = store.take_next()
    assert taken.id == "waiting" and len(taken.tries) == 1 and taken.tries[0].queued_at == 5.0
    assert Store(tmp_path).job("waiting").tries == taken.tries, "opened again: nothing changes"


def test_a_stop_puts_a_job_stuck_in_a_chunk_back_in_the_queue_within_seconds_and_its_json_lists_each_attempt(
    tmp_path,
):
    """The sweep ignores its cancel (a chunk in flight): the app's shutdown waits about
    STOP_WAIT_S for it, not 30 s, and queues it; the next app runs it again (it fails
    here), and GET /api/sweeps/{id} shows both attempts, neither's times overwritten."""
    release = threading.Event()
    started = threading.Event()

    def stuck(cfg, out, **kw):
        started.set()
        release.wait(30)  # a chunk that does not look at the cancel event
        raise pistonnes.SweepCancelled(str(out), 0, 1)

    root = tmp_path / "svc"
    svc = Service(root, run_sweep=stuck).__enter__()
    try:
        job = svc.submit(smoke()).json()["id"]
        assert started.wait(30)
    finally:
        t0 = time.monotonic()
        svc.__exit__(None, None, None)  # the lifespan's end: the worker stops
        stop_s = time.monotonic() - t0
    release.set()
    worker = svc.app.state.service.worker
    deadline = time.monotonic() + 10
    while not worker.stopped and time.monotonic() < deadline:  # the old thread ends before the next app
        time.sleep(0.05)
    assert stop_s < 3.0, stop_s
    assert Store(root).job(job).state == "queued"
    for name in ("alice", "bob", "admin"):  # the next app makes its own tokens
        Store(root).revoke_token(name)

    def fails(cfg, out, **kw):
        raise pistonnes.ExecutorError("stand-in")

    with Service(root, run_sweep=fails) as svc:
        end = wait(svc.client, svc.headers["alice"], job)
        body = svc.client.get(f"/api/sweeps/{job}", headers=svc.headers["alice"]).json()
    assert end["state"] == "failed" and body["attempts"] == 2
    first, second = body["attempt_times"]
    assert [first["attempt"], first["outcome"], second["attempt"], second["outcome"]] == [1, "requeued", 2, "failed"]
    assert first["queued_s"] < 2.0 and first["run_s"] >= 0 and second["queued_s"] >= 0 and second["run_s"] >= 0
    assert second["queued_at"] == first["ended_at"] and all(first[k] and second[k] for k in ("started_at", "ended_at"))
    assert body["timings"]["queued_s"] == pytest.approx(first["queued_s"], abs=1e-3), "the first wait, kept"
