"""A sweep's results folder: Parquet parts, baselines, manifest, lock.

    DIR/designs/part-CCCCCC-N.parquet   one or more files per chunk (pyarrow.dataset),
                                        once the sweep is complete
    DIR/designs.unfinished/             the same files while the sweep is unfinished
    DIR/replicates/rep-CCCCCC-N.parquet with [solver] replicates k >= 2, one row per
                                        design and replicate (its start, its own
                                        metrics); replicates.unfinished/ likewise
    DIR/baselines.parquet               one row per operating point
    DIR/baseline_replicates.parquet     with k >= 2, one row per operating point and replicate
    DIR/manifest.json                   config, chunking, completed chunks (io.manifest)
    DIR/.staging/                       files being written (same filesystem)
    DIR/.lock                           held (flock) while a sweep writes here

An unfinished sweep has no ``designs/`` folder: its chunks land in
``designs.unfinished/``, which is renamed ``designs/`` (one ``os.replace``) when the last
chunk is in place, before the manifest says ``complete``. So a plain reader of
``designs/`` (pandas, polars, DuckDB) gets the whole table or a "no such file" error,
never a partial table that looks whole; ``read_sweep`` reads an unfinished one with a
PartialSweepWarning. Every file is written in the staging folder and moved into place
with ``os.replace``; the manifest is rewritten the same way after a chunk's files are in
place. A reader sees whole files only; a killed run leaves a manifest that lists exactly
the chunks whose files are complete. The lock is an advisory ``flock`` on ``.lock``: the
kernel drops it when its process dies, so a dead run never blocks the next one.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq

from pistonnes.errors import FolderBusy, OutputError
from pistonnes.io import pid_lock
from pistonnes.io.parquet import write_atomic

MANIFEST = "manifest.json"
UNFINISHED = "designs.unfinished"  # the designs/ folder of a sweep that is not complete
BASELINE_REPLICATES = "baseline_replicates.parquet"
# each table of a chunk: its folder and the prefix of its files (the names never clash)
TABLES = {"designs": "part", "replicates": "rep"}
ROWS_PER_FILE = 131_072  # ~20-40 MB a file at ~70 columns


class SweepFolder:
    """The results folder of one sweep, locked for writing while open."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.designs = self.path / "designs"
        self.unfinished = self.path / UNFINISHED
        self.replicates = self.path / "replicates"
        self.staging = self.path / ".staging"
        self._lock_fd: int | None = None

    # ------------------------------------------------------------------ lock
    def lock(self) -> None:
        try:
            self._lock_fd = pid_lock.acquire(self.path / ".lock")
        except pid_lock.LockHeld as held:
            raise FolderBusy(str(self.path), held.holder) from None

    def unlock(self) -> None:
        if self._lock_fd is not None:
            pid_lock.release(self._lock_fd)
            self._lock_fd = None

    def __enter__(self):
        self.lock()
        return self

    def __exit__(self, *exc):
        self.unlock()

    # -------------------------------------------------------------- manifest
    def read_manifest(self) -> dict | None:
        p = self.path / MANIFEST
        if not p.exists():
            return None
        try:
            return json.loads(p.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise OutputError(
                f"{str(p)!r} cannot be read ({exc.__class__.__name__}); expected a pistonnes manifest", str(self.path)
            ) from None

    def write_manifest(self, manifest: dict) -> None:
        self.staging.mkdir(parents=True, exist_ok=True)
        tmp = self.staging / (MANIFEST + ".tmp")
        with open(tmp, "w") as f:
            json.dump(manifest, f, indent=1, sort_keys=True)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path / MANIFEST)

    def has_foreign_results(self) -> bool:
        """Results without a manifest: not ours to overwrite."""
        return (self.path / MANIFEST).exists() is False and (
            self.designs.exists() or self.unfinished.exists() or (self.path / "baselines.parquet").exists()
        )

    def _folders(self, table: str) -> tuple[Path, Path]:
        """A chunk table's folder once the sweep is complete, and while it is not."""
        done = self.path / table
        return done, self.path / (table + ".unfinished")

    # ----------------------------------------------------------------- files
    def reset_staging(self) -> None:
        shutil.rmtree(self.staging, ignore_errors=True)
        self.staging.mkdir(parents=True, exist_ok=True)

    def clear_results(self) -> None:
        """Remove designs, replicates, baselines and manifest (a fresh run into our own folder)."""
        for table in TABLES:
            for folder in self._folders(table):
                shutil.rmtree(folder, ignore_errors=True)
        for name in ("baselines.parquet", BASELINE_REPLICATES, MANIFEST):
            (self.path / name).unlink(missing_ok=True)

    def reopen_unfinished(self) -> None:
        """Before resuming: the chunks go back to designs.unfinished/ (replicates.unfinished/)
        where a run left them in designs/ (killed between the rename and the manifest's
        ``complete``, or written by a pistonnes that kept an unfinished sweep's chunks there)."""
        for table in TABLES:
            done, unfinished = self._folders(table)
            if not done.exists():
                continue
            if not unfinished.exists():
                os.replace(done, unfinished)
                continue
            for f in done.iterdir():
                os.replace(f, unfinished / f.name)
            done.rmdir()

    def remove_orphans(self, listed: set[str]) -> None:
        """Delete chunk files no completed chunk lists (left by a run killed between
        moving a chunk's files and recording it)."""
        for table in TABLES:
            unfinished = self._folders(table)[1]
            if unfinished.exists():
                for f in unfinished.iterdir():
                    if f.name not in listed:
                        f.unlink()

    def publish_designs(self) -> None:
        """Every chunk is in place: designs.unfinished/ becomes designs/, and
        replicates.unfinished/ replicates/ where there is one (the manifest is marked
        complete after this)."""
        self.unfinished.mkdir(parents=True, exist_ok=True)
        done, unfinished = self._folders("replicates")
        if unfinished.exists():
            os.replace(unfinished, done)
        os.replace(self.unfinished, self.designs)

    def write_chunk(self, chunk_index: int, table: pa.Table, kind: str = "designs") -> list[str]:
        """Write one chunk's rows of table ``kind`` (TABLES) through pyarrow.dataset into
        staging, then move the files into designs.unfinished/ (replicates.unfinished/);
        returns their names."""
        prefix = TABLES[kind]
        target = self._folders(kind)[1]
        work = self.staging / f"{kind}-{chunk_index:06d}"
        shutil.rmtree(work, ignore_errors=True)
        pads.write_dataset(
            table,
            work,
            format="parquet",
            schema=table.schema,
            basename_template=f"{prefix}-{chunk_index:06d}-{{i}}.parquet",
            max_rows_per_file=ROWS_PER_FILE,
            max_rows_per_group=min(ROWS_PER_FILE, 65_536),
            file_options=pads.ParquetFileFormat().make_write_options(compression="zstd"),
            existing_data_behavior="overwrite_or_ignore",
            use_threads=False,
        )
        target.mkdir(parents=True, exist_ok=True)
        names = sorted(f.name for f in work.iterdir())
        for name in names:
            os.replace(work / name, target / name)
        work.rmdir()
        return names

    def write_baselines(self, table: pa.Table) -> None:
        write_atomic(table, self.path / "baselines.parquet")

    def read_baselines(self) -> pa.Table:
        return pq.read_table(self.path / "baselines.parquet")

    def write_baseline_replicates(self, table: pa.Table) -> None:
        write_atomic(table, self.path / BASELINE_REPLICATES)

    def read_baseline_replicates(self) -> pa.Table:
        return pq.read_table(self.path / BASELINE_REPLICATES)


# ------------------------------------------------------------------- reading


def read_sweep(folder: str | Path) -> pd.DataFrame:
    """The designs table of a sweep folder as one DataFrame, one row per design in
    design_id order.

    ``df.attrs["units"]``: each column's unit; ``df.attrs["config"]``: the resolved
    config (a dict that pistonnes.load_config reads back; its [plots] the last run's);
    ``df.attrs["metadata"]``: the rest of the files' ``pistonnes.*`` metadata (config
    hash, versions, device, precision, axes, tuning, executor_faults: the manifest's
    totals where it records them). A folder without a pistonnes
    manifest is refused (NotASweep); an unfinished sweep's table (designs.unfinished/)
    is partial, and a warning (PartialSweepWarning) says so."""
    import warnings

    from pistonnes.errors import NotASweep

    sweep = SweepFolder(folder)
    shown = str(sweep.path)
    if not sweep.path.is_dir():
        raise NotASweep(shown, "is not a folder")
    for attempt in range(3):  # a sweep that finishes while we read moves its files once
        manifest = sweep.read_manifest()
        if manifest is None:
            raise NotASweep(shown, f"holds no {MANIFEST}")
        try:
            df = _read_listed(sweep, manifest)
            break
        except FileNotFoundError:
            if attempt == 2:
                raise
    if not manifest.get("complete"):
        done, total = len(manifest.get("chunks", {})), manifest.get("n_chunks", "?")
        warnings.warn(
            f"{shown!r} holds an unfinished sweep ({done} of {total} chunks): its table is partial",
            PartialSweepWarning,
            stacklevel=2,
        )
    return df


def _read_listed(sweep: SweepFolder, manifest: dict) -> pd.DataFrame:
    from pistonnes.io.parquet import read_metadata

    listed = sorted(f for c in manifest.get("chunks", {}).values() for f in c["files"])
    where = sweep.designs if manifest.get("complete") or not sweep.unfinished.exists() else sweep.unfinished
    files = [where / f for f in listed]
    if files:
        table = pads.dataset([str(f) for f in files], format="parquet").to_table()
        meta = read_metadata(files[0])
        df = table.to_pandas().sort_values("design_id").reset_index(drop=True)
    else:
        meta = {"config": manifest.get("config", {}), "units": {}}
        df = pd.DataFrame()
    df.attrs["units"] = meta.pop("units", {})
    df.attrs["config"] = with_plots(meta.pop("config", manifest.get("config", {})), manifest)
    df.attrs["metadata"] = with_faults(meta, manifest)
    return df


def with_faults(meta: dict, manifest: dict | None) -> dict:
    """A dataset's metadata with the executor faults its manifest records (the totals
    of the run that finished it) in place of the first file's (those before it was
    written)."""
    if manifest is not None and "executor_faults" in manifest:
        meta = {**meta, "executor_faults": manifest["executor_faults"]}
    return meta


def with_plots(config: dict, manifest: dict | None) -> dict:
    """A dataset's config with the [plots] that its manifest records (the last run's),
    where it records one: the maps of a finished dataset follow the last config given."""
    if manifest is None or "plots" not in manifest:
        return config
    out = {k: v for k, v in config.items() if k != "plots"}
    if manifest["plots"]:
        out["plots"] = manifest["plots"]
    return out


def finished_designs(folder: str | Path) -> tuple[Path, dict | None]:
    """The ``designs/`` folder of a finished sweep and its manifest (None for a dataset
    written without one), for the questions a finished sweep answers (maps, best
    designs). Refused: a folder that does not exist or holds no dataset (NotASweep), and
    an unfinished sweep (SweepUnfinished)."""
    from pistonnes.errors import NotASweep, SweepUnfinished

    sweep = SweepFolder(folder)
    shown = str(sweep.path)
    if not sweep.path.exists():
        raise NotASweep(shown, "does not exist")
    if not sweep.path.is_dir():
        raise NotASweep(shown, "is a file, not a folder")
    manifest = sweep.read_manifest()
    if manifest is not None and not manifest.get("complete"):
        raise SweepUnfinished(shown, len(manifest.get("chunks", {})), int(manifest.get("n_chunks", 0)))
    if not sweep.designs.is_dir():
        raise NotASweep(shown, "holds no sweep dataset (no designs/ folder)")
    if not any(sweep.designs.glob("*.parquet")):
        raise NotASweep(shown, "holds no sweep dataset (no Parquet files in designs/)")
    return sweep.designs, manifest


class PartialSweepWarning(UserWarning):
    """read_sweep of a sweep that is not complete: some designs are missing."""


def finished_metadata(folder: str | Path) -> dict:
    """The ``pistonnes.*`` metadata of a finished sweep's dataset (finished_designs's
    refusals), its [plots] the last run's."""
    from pistonnes.io.parquet import read_metadata

    designs, manifest = finished_designs(folder)
    meta = read_metadata(sorted(designs.glob("*.parquet"))[0])
    meta["config"] = with_plots(meta.get("config", {}), manifest)
    return with_faults(meta, manifest)
