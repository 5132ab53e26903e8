"""A sweep's results folder: Parquet parts, baselines, manifest, lock.

    DIR/designs/part-CCCCCC-N.parquet   one or more files per chunk (pyarrow.dataset)
    DIR/baselines.parquet               one row per operating point
    DIR/manifest.json                   config hash, chunking, completed chunks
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

import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq

from ..errors import OutputError
from .parquet import write_atomic

MANIFEST = "manifest.json"
ROWS_PER_FILE = 131_072  # ~20-40 MB a file at ~70 columns
FORMAT = 1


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
                raise OutputError(
                    f"--out {str(self.path)!r} is in use by a running pistonnes sweep ({holder}); expected a folder no other sweep is writing"
                ) from None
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
                f"{str(p)!r} cannot be read ({exc.__class__.__name__}); expected a pistonnes manifest"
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
