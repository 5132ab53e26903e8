"""The service's state: one SQLite database (``DIR/service.db``, WAL mode) of jobs and tokens.

Jobs: one row per submitted sweep, in submission order (``seq``): its owner (a token's
name), the TOML text and file name it came with, its state (``STATES``), how far it got
(the last ``SweepProgress``), its timings [s], its executor's faults (chunks rerun,
actors and nodes lost: ``faults``, '{}' until it finished) and, for a failed job, the
one-line error.
Attempts: one row per time a job was taken up (``attempts``, numbered from 1): when its
wait began (``queued_at``: the submission, or the moment the last attempt went back to the
queue), when it started and ended, and how it ended (``OUTCOMES``; NULL while it runs).
An attempt a dead server cut short keeps ``ended_at`` NULL (its end is not known) and
ends ``lost`` when the next start puts the job back in the queue. Rows are added, never
rewritten, so no attempt's times overwrite another's.
The results themselves are in ``DIR/jobs/<id>/``, the layout of ``pistonnes sweep``;
their manifest, not this database, says which chunks are done, so a job taken up again
after a restart resumes from it.

Tokens: a name, the SHA-256 of the token (never the token itself) and whether it is an
admin's. A token is 32 random bytes, so its hash cannot be reversed by trying guesses
and a plain hash lookup is enough (no slow password hash is needed).

WAL lets the server's request threads read while the job thread writes; every thread
has its own connection, and each write is one short transaction.
"""

from __future__ import annotations

import dataclasses
import json
import sqlite3
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

DATABASE = "service.db"
STATES = ("queued", "running", "succeeded", "failed", "cancelled")
FINAL = frozenset({"succeeded", "failed", "cancelled"})
ATTEMPT_COLUMNS = "job_id, n, queued_at, started_at, ended_at, outcome"
OUTCOMES = ("succeeded", "failed", "cancelled", "requeued", "lost")  # requeued: the server stopped it

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT UNIQUE NOT NULL,
    owner TEXT NOT NULL,
    name TEXT NOT NULL,
    config TEXT NOT NULL,
    state TEXT NOT NULL,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    phase TEXT,
    designs_done INTEGER NOT NULL DEFAULT 0,
    designs_total INTEGER NOT NULL,
    chunks_done INTEGER NOT NULL DEFAULT 0,
    chunks_total INTEGER NOT NULL DEFAULT 0,
    baselines_done INTEGER NOT NULL DEFAULT 0,
    baselines_total INTEGER NOT NULL DEFAULT 0,
    eta_s REAL,
    status_counts TEXT NOT NULL DEFAULT '{}',
    timings TEXT NOT NULL DEFAULT '{}',
    error TEXT,
    attempts INTEGER NOT NULL DEFAULT 0,
    chunks_resumed INTEGER NOT NULL DEFAULT 0,
    created_at REAL NOT NULL,
    started_at REAL,
    finished_at REAL,
    faults TEXT NOT NULL DEFAULT '{}'
);
CREATE INDEX IF NOT EXISTS jobs_by_state ON jobs (state, seq);
CREATE TABLE IF NOT EXISTS attempts (
    job_id TEXT NOT NULL,
    n INTEGER NOT NULL,
    queued_at REAL NOT NULL,
    started_at REAL NOT NULL,
    ended_at REAL,
    outcome TEXT,
    PRIMARY KEY (job_id, n)
);
CREATE TABLE IF NOT EXISTS tokens (
    name TEXT PRIMARY KEY,
    hash TEXT UNIQUE NOT NULL,
    admin INTEGER NOT NULL,
    created_at REAL NOT NULL
);
"""

# columns added after the first release: (name, declaration) for a database made before
ADDED_COLUMNS = (("faults", "TEXT NOT NULL DEFAULT '{}'"),)


@dataclass(frozen=True)
class AttemptRow:
    """One attempt of a job (times are Unix seconds [s]; ``ended_at`` None while it
    runs, or where a dead server cut it short)."""

    job_id: str
    n: int
    queued_at: float
    started_at: float
    ended_at: float | None
    outcome: str | None

    @property
    def queued_s(self) -> float:
        return self.started_at - self.queued_at

    @property
    def run_s(self) -> float | None:
        return None if self.ended_at is None else self.ended_at - self.started_at


@dataclass(frozen=True)
class JobRow:
    """One job as the database holds it (times are Unix seconds [s])."""

    seq: int
    id: str
    owner: str
    name: str
    config: str
    state: str
    cancel_requested: bool
    phase: str | None
    designs_done: int
    designs_total: int
    chunks_done: int
    chunks_total: int
    baselines_done: int
    baselines_total: int
    eta_s: float | None
    status_counts: dict
    timings: dict
    error: str | None
    attempts: int
    chunks_resumed: int
    created_at: float
    started_at: float | None
    finished_at: float | None
    faults: dict = field(default_factory=dict)  # the executor's (pistonnes.sweep.executors.NO_FAULTS)
    tries: tuple[AttemptRow, ...] = ()  # its attempts, first first (Store.attempts)

    @classmethod
    def from_sql(cls, row: sqlite3.Row) -> JobRow:
        d = dict(row)
        d.pop("queued_at", None)  # the attempts' rows carry it
        d["cancel_requested"] = bool(d["cancel_requested"])
        d["status_counts"] = json.loads(d["status_counts"])
        d["timings"] = json.loads(d["timings"])
        d["faults"] = json.loads(d.get("faults") or "{}")
        return cls(**d)


@dataclass(frozen=True)
class TokenRow:
    name: str
    admin: bool
    created_at: float


class Store:
    """The database under ``root``, created on first use; safe to share between threads."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.path = self.root / DATABASE
        self._local = threading.local()
        self.root.mkdir(parents=True, exist_ok=True)
        self._db().executescript(SCHEMA)
        self._migrate()

    def _migrate(self) -> None:
        """Bring a database an older server made up to date: the columns of ADDED_COLUMNS
        (the executor's faults, empty) and ``jobs.queued_at`` (when the job last entered the
        queue) added where missing; ``attempts`` (made by SCHEMA where missing) starts
        empty, so a job of before has no attempt rows."""
        with self._tx() as db:
            columns = {r[1] for r in db.execute("PRAGMA table_info(jobs)")}
            for name, declaration in (*ADDED_COLUMNS, ("queued_at", "REAL")):
                if name not in columns:
                    db.execute(f"ALTER TABLE jobs ADD COLUMN {name} {declaration}")

    # ------------------------------------------------------------ connection
    def _db(self) -> sqlite3.Connection:
        db = getattr(self._local, "db", None)
        if db is None:
            db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            db.row_factory = sqlite3.Row
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=NORMAL")  # WAL: durable at each checkpoint, never corrupt
            db.execute("PRAGMA busy_timeout=30000")
            self._local.db = db
        return db

    class _Transaction:
        def __init__(self, db: sqlite3.Connection):
            self.db = db

        def __enter__(self) -> sqlite3.Connection:
            self.db.execute("BEGIN IMMEDIATE")
            return self.db

        def __exit__(self, kind, *rest):
            self.db.execute("COMMIT" if kind is None else "ROLLBACK")

    def _tx(self) -> _Transaction:
        return Store._Transaction(self._db())

    # ------------------------------------------------------------------ jobs
    def add_job(self, job_id: str, owner: str, name: str, config: str, designs_total: int) -> JobRow:
        now = time.time()
        with self._tx() as db:
            db.execute(
                "INSERT INTO jobs (id, owner, name, config, state, designs_total, created_at, queued_at)"
                " VALUES (?, ?, ?, ?, 'queued', ?, ?, ?)",
                (job_id, owner, name, config, designs_total, now, now),
            )
        return self.job(job_id)

    def job(self, job_id: str) -> JobRow | None:
        row = self._db().execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return dataclasses.replace(JobRow.from_sql(row), tries=tuple(self.attempts(job_id))) if row else None

    def jobs(self, owner: str | None = None) -> list[JobRow]:
        """Every job (``owner``: only that owner's), in submission order."""
        if owner is None:
            rows = self._db().execute("SELECT * FROM jobs ORDER BY seq").fetchall()
        else:
            rows = self._db().execute("SELECT * FROM jobs WHERE owner = ? ORDER BY seq", (owner,)).fetchall()
        tries: dict[str, list[AttemptRow]] = {}
        for r in self._db().execute(f"SELECT {ATTEMPT_COLUMNS} FROM attempts ORDER BY job_id, n"):
            tries.setdefault(r[0], []).append(AttemptRow(*r))
        return [dataclasses.replace(JobRow.from_sql(r), tries=tuple(tries.get(r["id"], ()))) for r in rows]

    def counts(self) -> dict[str, int]:
        """Jobs per state (every state named, zero where none)."""
        counts = dict.fromkeys(STATES, 0)
        for state, n in self._db().execute("SELECT state, COUNT(*) FROM jobs GROUP BY state"):
            counts[state] = n
        return counts

    def designs_integrated(self) -> int:
        return int(self._db().execute("SELECT COALESCE(SUM(designs_done), 0) FROM jobs").fetchone()[0])

    def recover(self) -> list[str]:
        """At start-up: a job left ``running`` by a server that died goes back to the
        queue (at its place: the queue is in submission order) to resume from its
        manifest, or ends ``cancelled`` if its cancel was asked for; returns their ids."""
        now = time.time()
        with self._tx() as db:
            rows = db.execute("SELECT id, cancel_requested FROM jobs WHERE state = 'running'").fetchall()
            for job_id, cancelled in rows:
                if cancelled:
                    db.execute(
                        "UPDATE jobs SET state = 'cancelled', eta_s = NULL, finished_at = ? WHERE id = ?",
                        (now, job_id),
                    )
                else:
                    db.execute(
                        "UPDATE jobs SET state = 'queued', eta_s = NULL, queued_at = ? WHERE id = ?", (now, job_id)
                    )
                _end_attempt(db, job_id, "lost", None)
        return [r[0] for r in rows]

    def take_next(self) -> JobRow | None:
        """The first queued job, marked running (one transaction: never taken twice)."""
        with self._tx() as db:
            row = db.execute(
                "SELECT id, attempts, COALESCE(queued_at, created_at) FROM jobs WHERE state = 'queued' ORDER BY seq LIMIT 1"
            ).fetchone()
            if row is None:
                return None
            now = time.time()
            db.execute(
                "UPDATE jobs SET state = 'running', attempts = attempts + 1, started_at = ? WHERE id = ?",
                (now, row[0]),
            )
            db.execute(
                "INSERT OR REPLACE INTO attempts (job_id, n, queued_at, started_at) VALUES (?, ?, ?, ?)",
                (row[0], row[1] + 1, row[2], now),
            )
        return self.job(row[0])

    def attempts(self, job_id: str) -> list[AttemptRow]:
        """The job's attempts, first first."""
        query = f"SELECT {ATTEMPT_COLUMNS} FROM attempts WHERE job_id = ? ORDER BY n"
        rows = self._db().execute(query, (job_id,)).fetchall()
        return [AttemptRow(*r) for r in rows]

    def queue_length(self) -> int:
        return int(self._db().execute("SELECT COUNT(*) FROM jobs WHERE state = 'queued'").fetchone()[0])

    def record_progress(self, job_id: str, p) -> None:
        """The job's last SweepProgress."""
        with self._tx() as db:
            db.execute(
                "UPDATE jobs SET phase = ?, designs_done = ?, designs_total = ?, chunks_done = ?, chunks_total = ?,"
                " baselines_done = ?, baselines_total = ?, eta_s = ?, status_counts = ? WHERE id = ?",
                (
                    p.phase,
                    p.designs_done,
                    p.designs_total,
                    p.chunks_done,
                    p.chunks_total,
                    p.baselines_done,
                    p.baselines_total,
                    p.eta_s,
                    json.dumps(p.status_counts, sort_keys=True),
                    job_id,
                ),
            )

    def record_resumed(self, job_id: str, chunks: int) -> None:
        with self._tx() as db:
            db.execute("UPDATE jobs SET chunks_resumed = ? WHERE id = ?", (chunks, job_id))

    def finish(
        self,
        job_id: str,
        state: str,
        *,
        error: str | None = None,
        timings: dict | None = None,
        status_counts: dict | None = None,
        faults: dict | None = None,
    ) -> None:
        """The job ends in ``state`` (one of FINAL), with its executor's ``faults``."""
        assert state in FINAL, state
        sets = ["state = ?", "finished_at = ?", "eta_s = ?", "error = ?"]
        values: list = [state, time.time(), 0.0 if state == "succeeded" else None, error]
        if timings is not None:
            sets.append("timings = ?")
            values.append(json.dumps(timings, sort_keys=True))
        if status_counts is not None:
            sets.append("status_counts = ?")
            values.append(json.dumps(status_counts, sort_keys=True))
        if faults is not None:
            sets.append("faults = ?")
            values.append(json.dumps(faults, sort_keys=True))
        with self._tx() as db:
            db.execute(f"UPDATE jobs SET {', '.join(sets)} WHERE id = ?", (*values, job_id))
            _end_attempt(db, job_id, state, values[1])

    def requeue(self, job_id: str, attempt: int | None = None) -> None:
        """A running job the server stopped (a shutdown, not a cancel) waits again;
        with ``attempt``, only while that attempt is the one running (a late stop of an
        attempt gone by never puts a later one back)."""
        now = time.time()
        where = "id = ? AND state = 'running'" + (" AND attempts = ?" if attempt is not None else "")
        args = (now, job_id) if attempt is None else (now, job_id, attempt)
        with self._tx() as db:
            moved = db.execute(
                f"UPDATE jobs SET state = 'queued', eta_s = NULL, queued_at = ? WHERE {where}", args
            ).rowcount
            if moved:
                _end_attempt(db, job_id, "requeued", now)

    def request_cancel(self, job_id: str) -> str:
        """Cancel a job: a queued one ends ``cancelled`` now, a running one is flagged
        (its worker stops it between chunks); returns the state it is in afterwards."""
        with self._tx() as db:
            row = db.execute("SELECT state FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None:
                return ""
            if row[0] == "queued":
                db.execute(
                    "UPDATE jobs SET state = 'cancelled', cancel_requested = 1, finished_at = ? WHERE id = ?",
                    (time.time(), job_id),
                )
                return "cancelled"
            if row[0] == "running":
                db.execute("UPDATE jobs SET cancel_requested = 1 WHERE id = ?", (job_id,))
            return row[0]

    def delete_job(self, job_id: str) -> bool:
        """Remove a job's row unless it is running; False where it is running."""
        with self._tx() as db:
            row = db.execute("SELECT state FROM jobs WHERE id = ?", (job_id,)).fetchone()
            if row is None or row[0] == "running":
                return False
            db.execute("DELETE FROM jobs WHERE id = ?", (job_id,))
            db.execute("DELETE FROM attempts WHERE job_id = ?", (job_id,))
        return True

    # ---------------------------------------------------------------- tokens
    def add_token(self, name: str, token_hash: str, admin: bool) -> bool:
        """False where the name is taken."""
        try:
            with self._tx() as db:
                db.execute(
                    "INSERT INTO tokens (name, hash, admin, created_at) VALUES (?, ?, ?, ?)",
                    (name, token_hash, int(admin), time.time()),
                )
        except sqlite3.IntegrityError:
            return False
        return True

    def token_by_hash(self, token_hash: str) -> TokenRow | None:
        row = self._db().execute("SELECT name, admin, created_at FROM tokens WHERE hash = ?", (token_hash,)).fetchone()
        return TokenRow(row[0], bool(row[1]), row[2]) if row else None

    def tokens(self) -> list[TokenRow]:
        rows = self._db().execute("SELECT name, admin, created_at FROM tokens ORDER BY name").fetchall()
        return [TokenRow(r[0], bool(r[1]), r[2]) for r in rows]

    def revoke_token(self, name: str) -> bool:
        with self._tx() as db:
            return db.execute("DELETE FROM tokens WHERE name = ?", (name,)).rowcount > 0


def _end_attempt(db: sqlite3.Connection, job_id: str, outcome: str, ended_at: float | None) -> None:
    """The job's attempt under way ends with ``outcome`` (an attempt already ended stays)."""
    db.execute(
        "UPDATE attempts SET outcome = ?, ended_at = ? WHERE job_id = ? AND outcome IS NULL",
        (outcome, ended_at, job_id),
    )
