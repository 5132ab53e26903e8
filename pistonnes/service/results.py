"""What the service sends of a job's results: its status as JSON, the dataset as one
Parquet file, the best designs, the maps. Every path is made here from the job's folder
and a name checked against what is in it, so no request reaches a file outside it.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from pathlib import Path

from pistonnes.service.store import AttemptRow, JobRow

TIMINGS = ("queued_s", "compile_s", "kernels_s", "writing_s", "maps_s", "wall_s")
PLOT_NAME = re.compile(r"^[A-Za-z0-9_.=+-]+$")


def _iso(t: float | None) -> str | None:
    if t is None:
        return None
    import datetime

    return datetime.datetime.fromtimestamp(t, datetime.UTC).isoformat(timespec="seconds").replace("+00:00", "Z")


def status_json(job: JobRow) -> dict:
    """A job's status (GET /api/sweeps/{id}): state, progress, status counts, timings [s],
    its executor's faults (chunks rerun, actors and nodes lost, and which: zeros for a
    job without any, {} before it finished), the error of a failed job."""
    total = job.designs_total + job.baselines_total
    fraction = 1.0 if job.state == "succeeded" else ((job.designs_done + job.baselines_done) / total if total else 0.0)
    return {
        "id": job.id,
        "name": job.name,
        "owner": job.owner,
        "state": job.state,
        "phase": job.phase,
        "designs_done": job.designs_done,
        "designs_total": job.designs_total,
        "chunks_done": job.chunks_done,
        "chunks_total": job.chunks_total,
        "baselines_done": job.baselines_done,
        "baselines_total": job.baselines_total,
        "fraction": fraction,
        "eta_s": job.eta_s,
        "status_counts": job.status_counts,
        "timings": {k: job.timings.get(k) for k in TIMINGS},
        "faults": job.faults,
        "error": job.error,
        "cancel_requested": job.cancel_requested,
        "attempts": job.attempts,
        "attempt_times": [attempt_json(a) for a in job.tries],
        "chunks_resumed": job.chunks_resumed,
        "created_at": _iso(job.created_at),
        "started_at": _iso(job.started_at),
        "finished_at": _iso(job.finished_at),
    }


def attempt_json(a: AttemptRow) -> dict:
    """One attempt: when its wait began, when it started and ended (UTC), those as
    seconds (``queued_s`` its wait, ``run_s`` its run; null while running or where a dead
    server cut it short), and how it ended (null while running)."""
    return {
        "attempt": a.n,
        "queued_at": _iso(a.queued_at),
        "started_at": _iso(a.started_at),
        "ended_at": _iso(a.ended_at),
        "queued_s": round(a.queued_s, 3),
        "run_s": None if a.run_s is None else round(a.run_s, 3),
        "outcome": a.outcome,
    }


def export_designs(folder: Path, cache: Path) -> Path:
    """The whole designs dataset of a finished job as one Parquet file, in design_id
    order, its schema metadata (units, config, versions) and field metadata kept;
    written into ``cache`` under a temporary name of its own and renamed into place, so
    that first downloads at the same time each write a whole file and all send one; then
    reused."""
    import pyarrow.dataset as pads
    import pyarrow.parquet as pq

    from pistonnes.io.dataset import SweepFolder

    out = cache / "designs.parquet"
    if out.exists():
        return out
    manifest = SweepFolder(folder).read_manifest() or {}
    files = sorted(str(folder / "designs" / f) for c in manifest.get("chunks", {}).values() for f in c["files"])
    schema = pq.read_schema(files[0])
    table = pads.dataset(files, format="parquet", schema=schema).to_table()
    table = table.sort_by("design_id").replace_schema_metadata(_with_faults(schema.metadata, manifest))
    cache.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".designs.parquet.", suffix=".tmp", dir=cache)
    try:
        with os.fdopen(fd, "wb") as f:
            pq.write_table(table, f, compression="zstd")
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def _with_faults(metadata: dict | None, manifest: dict) -> dict:
    """A part's schema metadata with the manifest's executor faults (the totals of the
    run that finished the job) in place of the part's own (those before it was written)."""
    out = dict(metadata or {})
    if "executor_faults" in manifest:
        out[b"pistonnes.executor_faults"] = json.dumps(manifest["executor_faults"], sort_keys=True).encode()
    return out


def plot_names(folder: Path) -> list[str]:
    plots = folder / "plots"
    return sorted(p.stem for p in plots.glob("*.png")) if plots.is_dir() else []


def plot_path(folder: Path, name: str) -> Path | None:
    """The map ``name`` (without .png) of the job, or None: only names the folder
    lists are served, so '../x' or an absolute path never is."""
    if not PLOT_NAME.match(name) or name not in plot_names(folder):
        return None
    return folder / "plots" / f"{name}.png"


def _clean(value):
    """A JSON value: NaN and infinities become null (never a number), numpy scalars plain."""
    if hasattr(value, "item"):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _rows(table) -> list[dict]:
    return [{k: _clean(v) for k, v in row.items()} for row in table.to_dict(orient="records")]


def best_json(folder: Path, metric: str, n: int) -> dict:
    """The best designs (pistonnes best) as JSON: ``rows`` are the designs that are ok
    and significantly better than the 2-DOF baseline, best first (ΔV [%] and its se),
    with the operating point and rank there; ``robust`` the design whose worst point is
    best, ``default`` the config's own design at each point."""
    from pistonnes.analysis.best import best_from_folder

    b = best_from_folder(folder, metric=metric, n=n)
    best = b.best.sort_values(["dV", *b.points], ascending=[False] + [True] * len(b.points), kind="stable")
    return {
        "metric": b.metric,
        "n": n,
        "points": b.points,
        "design": b.design,
        "units": {c: b.units.get(c, "") for c in [*b.points, *b.design]} | {"dV": "%", "se": "%"},
        "rows": _rows(best),
        "robust": _rows(b.robust),
        "robust_reason": b.robust_reason,
        "default": _rows(b.default),
    }
