"""A sweep folder's manifest and the decision to start, resume or refuse a sweep there.

``manifest.json`` (format 2) records what defines the folder's results and how far the
sweep got:

- ``config``: the resolved config that the results depend on (without the device choice,
  the history stride and [plots]) and ``config_hash``, its hash;
- ``device_kind`` ('cpu' or 'cuda': the two round differently), ``n_designs``,
  ``n_ops``, ``chunk_size``, ``n_chunks`` (a resumed sweep keeps its chunking, hence
  its files);
- ``baselines`` (null until baselines.parquet is in place), ``chunks`` (per design chunk
  whose files are in place: its files, rows and status counts), ``complete``,
  ``status_counts``, ``device`` and ``executor_faults`` (the finishing run's executor:
  chunks rerun, actors and nodes lost, and which; pistonnes.sweep.executors) once
  complete;
- ``tuning``: the kernel tuning of the run that last wrote here (speed only: a resume may
  use another; each Parquet file records the one that computed it);
- ``plots``: the ``[plots]`` section of the run that last opened the folder, which the
  maps draw (``{}``: the default maps). [plots] is not part of the results' config or
  hash: a resume or a rerun with another one is accepted and redraws the maps.

:func:`open_sweep` refuses a folder that holds foreign results, another config's results
(naming each differing setting), an unfinished sweep without ``resume``, or a sweep
begun on another kind of device; all are typed errors (pistonnes.errors).
"""

from __future__ import annotations

import collections
import json

from pistonnes.config import with_later_keys, without
from pistonnes.errors import ChunkSizeMismatch, ConfigMismatch, DeviceKindMismatch, ForeignResults, UnfinishedSweep
from pistonnes.io.dataset import SweepFolder

FORMAT = 2


class Manifest:
    """The manifest of an open SweepFolder; every ``record_*`` rewrites it atomically."""

    def __init__(self, folder: SweepFolder, data: dict):
        self.folder = folder
        self.data = data

    @property
    def complete(self) -> bool:
        return bool(self.data.get("complete"))

    @property
    def chunk_size(self) -> int:
        return int(self.data["chunk_size"])

    @property
    def n_chunks(self) -> int:
        return int(self.data["n_chunks"])

    @property
    def chunks_done(self) -> int:
        return len(self.data["chunks"])

    @property
    def baselines_done(self) -> bool:
        return self.data.get("baselines") is not None

    def is_done(self, chunk: int) -> bool:
        return str(chunk) in self.data["chunks"]

    def rows_done(self) -> int:
        return sum(c["rows"] for c in self.data["chunks"].values())

    def status_counts(self) -> dict[str, int]:
        counts: collections.Counter = collections.Counter()
        for c in self.data["chunks"].values():
            counts.update(c["status"])
        return dict(counts)

    def listed_files(self) -> set[str]:
        return {f for c in self.data["chunks"].values() for f in (*c["files"], *c.get("replicate_files", ()))}

    def write(self) -> None:
        self.folder.write_manifest(self.data)

    def record_baselines(self, rows: int) -> None:
        self.data["baselines"] = {"rows": rows}
        self.write()

    def record_chunk(
        self, chunk: int, files: list[str], rows: int, status: dict[str, int], replicate_files: list[str] = ()
    ) -> None:
        """Chunk ``chunk``'s files are in designs.unfinished/ (and its replicates' in
        replicates.unfinished/): list them (after they moved in place)."""
        record = {"files": files, "rows": rows, "status": status}
        if replicate_files:
            record["replicate_files"] = list(replicate_files)
        self.data["chunks"][str(chunk)] = record
        self.write()

    def finish(self, device: str, faults: dict | None = None) -> dict[str, int]:
        """Every chunk is recorded: designs.unfinished/ becomes designs/, then the
        manifest says complete (io.dataset), with the executor's ``faults``."""
        self.folder.publish_designs()
        counts = self.status_counts()
        self.data.update(status_counts=counts, complete=True, device=device)
        if faults is not None:
            self.data["executor_faults"] = faults
        self.write()
        return counts


def open_sweep(
    folder: SweepFolder,
    *,
    config: dict,
    config_hash: str,
    device_kind: str,
    n_designs: int,
    n_ops: int,
    chunk_size: int,
    n_chunks: int,
    resume: bool,
    tuning: dict,
    chunk_size_asked: int | None = None,
    plots: dict | None = None,
    ignored: tuple[str, ...] = (),
) -> Manifest:
    """Start a sweep in the locked ``folder``, or take up the one there.

    A complete sweep of the same config comes back as it is (``complete``); an unfinished
    one is resumed when ``resume`` (its staging cleared, files no chunk lists removed);
    an empty folder, or one of our own without a manifest's results, starts afresh.
    Anything else is refused with a typed error, before a file is touched: a resume
    keeps its chunking, so a ``chunk_size_asked`` (an explicit chunk size) other than
    the folder's is refused too. ``config`` is compared without the settings that
    ``ignored`` names (a manifest written before they were left out may hold them);
    ``plots``, the [plots] section of this run, is recorded in the manifest of a folder
    taken up, for the maps to draw (it does not change the results)."""
    path = str(folder.path)
    data = folder.read_manifest()
    if data is None and folder.has_foreign_results():
        raise ForeignResults(path)
    if data is not None:
        hashes = (str(data.get("config_hash")), config_hash)
        if data.get("config") is not None:  # compare setting by setting, to name them
            # a manifest written before a key existed holds its default (sections.LATER_KEYS)
            there = without(with_later_keys(data["config"]), ignored)
            differences = config_differences(there, without(with_later_keys(config), ignored))
            if differences:
                raise ConfigMismatch(path, differences, hashes)
        elif hashes[0] != hashes[1]:  # a format-1 manifest: its hash alone
            raise ConfigMismatch(path, [], hashes)
        manifest = Manifest(folder, data)
        if manifest.complete:
            if data.get("plots") != plots:
                data["plots"] = plots
                manifest.write()
            return manifest
        if not resume:
            raise UnfinishedSweep(path, manifest.chunks_done, manifest.n_chunks)
        if data.get("device_kind") != device_kind:
            raise DeviceKindMismatch(path, str(data.get("device_kind")), device_kind)
        if chunk_size_asked is not None and chunk_size_asked != manifest.chunk_size:
            raise ChunkSizeMismatch(path, manifest.chunk_size, chunk_size_asked)
        folder.reset_staging()
        folder.reopen_unfinished()
        folder.remove_orphans(manifest.listed_files())
        data.update(tuning=tuning, plots=plots)
        manifest.write()
        return manifest
    folder.clear_results()
    data = dict(
        format=FORMAT,
        config=config,
        config_hash=config_hash,
        device_kind=device_kind,
        n_designs=n_designs,
        n_ops=n_ops,
        chunk_size=chunk_size,
        n_chunks=n_chunks,
        chunks={},
        baselines=None,
        complete=False,
        tuning=tuning,
        plots=plots,
    )
    folder.reset_staging()
    manifest = Manifest(folder, data)
    manifest.write()
    return manifest


# --------------------------------------------------------------- config differences


def config_differences(there: dict, here: dict) -> list[tuple[str, str, str]]:
    """(setting, value there, value here) for every setting in which two resolved
    configs (Config.to_dict) differ, in ``here``'s order (the schema's: a manifest's is
    sorted); 'not set' where one lacks it.
    Settings are written ``[section] key`` (``[sweep] k_t``, ``[plots] maps``)."""
    a, b = _flat(there), _flat(here)
    out = []
    for key in list(b) + [k for k in a if k not in b]:
        va, vb = a.get(key, _MISSING), b.get(key, _MISSING)
        if _canonical(va) != _canonical(vb):
            out.append((key, _shown(va), _shown(vb)))
    return out


_MISSING = object()


def _flat(config: dict) -> dict:
    out = {}
    for section, keys in config.items():
        if section == "absorber":  # one table, or [[absorber]] tables: their number first
            out["number of absorbers"] = len(keys) if isinstance(keys, list) else 1
        if isinstance(keys, dict):
            for key, value in keys.items():
                out[f"[{section}] {key}"] = value
        elif isinstance(keys, list) and keys and all(isinstance(t, dict) for t in keys):
            # [[absorber]] tables: [absorber.2] k_t, as the config's own messages name them
            for j, table in enumerate(keys, start=1):
                for key, value in table.items():
                    out[f"[{section}.{j}] {key}"] = value
        else:
            out[f"[{section}]"] = keys
    return out


def _canonical(value) -> str:
    if value is _MISSING:
        return "\0missing"
    return json.dumps(value, sort_keys=True, default=list)


def _shown(value) -> str:
    """A value as TOML writes it ('not set' when absent)."""
    if value is _MISSING:
        return "not set"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)  # the shortest text that reads back the same number
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_shown(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_shown(v)}" for k, v in value.items()) + "}"
    return str(value)
