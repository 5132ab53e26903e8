"""A sweep's results folder: Parquet parts, baselines, manifest, lock.

    DIR/designs/part-CCCCCC-N.parquet   one or more files per chunk (pyarrow.dataset)
    DIR/baselines.parquet               one row per operating point
    DIR/manifest.json                   config, chunking, completed chunks (io.manifest)
    DIR/.staging/                       files being written (same filesystem)
    DIR/.lock                           held (flock) while a sweep writes here

Every file is written in the staging folder and moved into place with ``os.replace``;
the manifest is rewritten the same way after a chunk's files are in place. A reader of
``designs/`` sees whole files only; a killed run leaves a manifest that lists exactly
the chunks whose files are complete. The lock is an advisory ``flock`` on ``.lock``: the
kernel drops it when its process dies, so a dead run never blocks the next one.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import shutil
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq

from ..errors import FolderBusy, OutputError
from .parquet import write_atomic

MANIFEST = "manifest.json"
ROWS_PER_FILE = 131_072  # ~20-40 MB a file at ~70 columns


class SweepFolder:
    """The results folder of one sweep, locked for writing while open."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.designs = self.path / "designs"
        self.staging = self.path / ".staging"
        self._lock_fd: int | None = None

    # ------------------------------------------------------------------ lock
    def lock(self) -> None:
        self.path.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise FolderBusy(str(self.path), holder) from None
            raise
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}".encode(), 0)
        self._lock_fd = fd

    def unlock(self) -> None:
        if self._lock_fd is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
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
            self.designs.exists() or (self.path / "baselines.parquet").exists()
        )

    # ----------------------------------------------------------------- files
    def reset_staging(self) -> None:
        shutil.rmtree(self.staging, ignore_errors=True)
        self.staging.mkdir(parents=True, exist_ok=True)

    def clear_results(self) -> None:
        """Remove designs, baselines and manifest (a fresh run into our own folder)."""
        shutil.rmtree(self.designs, ignore_errors=True)
        for name in ("baselines.parquet", MANIFEST):
            (self.path / name).unlink(missing_ok=True)

    def remove_orphans(self, listed: set[str]) -> None:
        """Delete design files no completed chunk lists (left by a run killed between
        moving a chunk's files and recording it)."""
        if self.designs.exists():
            for f in self.designs.iterdir():
                if f.name not in listed:
                    f.unlink()

    def write_chunk(self, chunk_index: int, table: pa.Table) -> list[str]:
        """Write one chunk's rows through pyarrow.dataset into staging, then move the
        files into designs/; returns their names."""
        work = self.staging / f"chunk-{chunk_index:06d}"
        shutil.rmtree(work, ignore_errors=True)
        pads.write_dataset(
            table,
            work,
            format="parquet",
            schema=table.schema,
            basename_template=f"part-{chunk_index:06d}-{{i}}.parquet",
            max_rows_per_file=ROWS_PER_FILE,
            max_rows_per_group=min(ROWS_PER_FILE, 65_536),
            file_options=pads.ParquetFileFormat().make_write_options(compression="zstd"),
            existing_data_behavior="overwrite_or_ignore",
            use_threads=False,
        )
        self.designs.mkdir(parents=True, exist_ok=True)
        names = sorted(f.name for f in work.iterdir())
        for name in names:
            os.replace(work / name, self.designs / name)
        work.rmdir()
        return names

    def write_baselines(self, table: pa.Table) -> None:
        write_atomic(table, self.path / "baselines.parquet")

    def read_baselines(self) -> pa.Table:
        return pq.read_table(self.path / "baselines.parquet")


# ------------------------------------------------------------------- reading


def read_sweep(folder: str | Path) -> pd.DataFrame:
    """The designs table of a sweep folder as one DataFrame, one row per design in
    design_id order.

    ``df.attrs["units"]``: each column's unit; ``df.attrs["config"]``: the resolved
    config (a dict that pistonnes.load_config reads back); ``df.attrs["metadata"]``: the
    rest of the files' ``pistonnes.*`` metadata (config hash, versions, device,
    precision, axes, tuning). A folder without a pistonnes manifest is refused
    (NotASweep); an unfinished sweep's table is partial, and a warning
    (PartialSweepWarning) says so."""
    import warnings

    from ..errors import NotASweep
    from .parquet import read_metadata

    sweep = SweepFolder(folder)
    shown = str(sweep.path)
    if not sweep.path.is_dir():
        raise NotASweep(shown, "is not a folder")
    manifest = sweep.read_manifest()
    if manifest is None:
        raise NotASweep(shown, f"holds no {MANIFEST}")
    listed = sorted(f for c in manifest.get("chunks", {}).values() for f in c["files"])
    if not manifest.get("complete"):
        done, total = len(manifest.get("chunks", {})), manifest.get("n_chunks", "?")
        warnings.warn(
            f"{shown!r} holds an unfinished sweep ({done} of {total} chunks): its table is partial",
            PartialSweepWarning,
            stacklevel=2,
        )
    files = [sweep.designs / f for f in listed]
    if files:
        table = pads.dataset([str(f) for f in files], format="parquet").to_table()
        meta = read_metadata(files[0])
        df = table.to_pandas().sort_values("design_id").reset_index(drop=True)
    else:
        meta = {"config": manifest.get("config", {}), "units": {}}
        df = pd.DataFrame()
    df.attrs["units"] = meta.pop("units", {})
    df.attrs["config"] = meta.pop("config", manifest.get("config", {}))
    df.attrs["metadata"] = meta
    return df


class PartialSweepWarning(UserWarning):
    """read_sweep of a sweep that is not complete: some designs are missing."""
