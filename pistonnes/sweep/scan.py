"""``pistonnes sweep``: a design-space scan from config to Parquet dataset.

Two phases, each in chunks of designs that one launch integrates:
1. baselines: the 2-DOF piston at every operating point (op_id), written to
   ``baselines.parquet`` once all are done;
2. designs: the 3-DOF piston with absorber for every design, each chunk's rows (swept
   parameters, metrics, improvements over its baseline, the baseline's metrics as
   ``base_*``) written as Parquet parts, recorded in the manifest as they land.
An interrupted sweep resumes at the first unrecorded chunk and gives the same dataset.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__
from ..config import Config, field_spec
from ..drive.angle_grid import check_trace_speed
from ..drive.tables import Drive, OperatingPoint, build_drive
from ..errors import OutputError
from ..host import available_cores
from ..io.dataset import FORMAT, SweepFolder
from ..io.parquet import to_arrow
from ..io.traces import load_pressure_traces, load_speed_traces
from ..layout import METRIC_NAMES, P
from ..statistics import improvement_columns, metric_columns
from .devices import resolve_devices
from .executors import (
    CpuPool,
    DeviceThreads,
    InlineCpu,
    Job,
    warm_kernels,
)
from .grid import Chunk, Grid, config_at, parse_sweep
from .runner import Batch, design_row

GPU_CHUNK = 1 << 18  # enough threads to fill an H100 several times over
CPU_CHUNK_MAX = 4096
DRIVE_CACHE = 32
HASH_IGNORES = ("solver.device", "solver.history_stride")


def sweep_hash(cfg: Config) -> str:
    """Hash of what defines a sweep's results: the config without the device choice."""
    return cfg.hash(ignore=HASH_IGNORES)


def default_chunk_size(n_designs: int, devices: list[str], workers: int) -> int:
    if devices[0].startswith("cuda"):
        return GPU_CHUNK
    return int(min(CPU_CHUNK_MAX, max(16, math.ceil(n_designs / (4 * workers)))))


@dataclass
class SweepResult:
    out: Path
    n_designs: int
    n_ops: int
    status_counts: dict
    chunks_run: int
    chunks_skipped: int
    wall_s: float
    integrate_s: float
    compile_s: float
    device: str
    already_complete: bool = False
    files: list = field(default_factory=list)
    plots_s: float = 0.0  # drawing the maps [s], part of wall_s


class Drives:
    """Drive tables by drive_id, built on first use, the last few kept."""

    def __init__(self, grid: Grid, pressure_traces, speed_traces):
        self.grid = grid
        self.traces = (pressure_traces, speed_traces)
        self._cache: collections.OrderedDict[int, Drive] = collections.OrderedDict()
        s = grid.base.solver
        self.dt, self.cycles = s.dt, s.warmup_cycles + s.eval_cycles

    def check_all(self) -> None:
        """Every drive's mean speed against the traces, before anything is written
        (building a drive is the expensive part; checking its speed is not)."""
        pressure, speed = self.traces
        for d in range(self.grid.n_drives):
            rpm = config_at(self.grid, self.grid.drive_values(d)).speed.speed_rpm
            if pressure is not None:
                check_trace_speed(pressure, rpm, "[pressure] trace")
            if speed is not None:
                check_trace_speed(speed, rpm, "[speed] trace")

    def get(self, drive_id: int) -> Drive:
        drive = self._cache.get(drive_id)
        if drive is None:
            cfg = config_at(self.grid, self.grid.drive_values(drive_id))
            drive = build_drive(OperatingPoint.from_config(cfg, *self.traces), self.dt, self.cycles)
            self._cache[drive_id] = drive
            if len(self._cache) > DRIVE_CACHE:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(drive_id)
        return drive


def build_batch(grid: Grid, chunk: Chunk, drives: Drives) -> Batch:
    """Per-design parameter rows of a chunk and the drives of its operating points."""
    params = np.repeat(design_row(grid.base)[None, :], len(chunk.ids), axis=0)
    for name, values in chunk.values.items():
        key = name.split(".")[1]
        column = "bore" if name == "engine.bore" else key
        if column in P and (name.split(".")[0] in ("piston", "absorber") or name == "engine.bore"):
            params[:, P[column]] = values
    unique, inverse = np.unique(chunk.drive_id, return_inverse=True)
    return Batch(params=params, op_index=inverse.astype(np.int64), drives=tuple(drives.get(int(d)) for d in unique))


def parameter_units(grid: Grid) -> dict[str, str]:
    units = {}
    for a in grid.axes:
        u = field_spec(a.name)["unit"]
        units[a.column] = "1" if u == "-" else u
    return units


def baseline_frame(grid: Grid, chunk: Chunk, res) -> pd.DataFrame:
    df = metric_columns(res.stats, res.flags, False).drop(
        columns=["gamma_peak", "gamma_peak_std", "rel_angle_peak", "rel_angle_peak_std", "bore_margin"]
    )
    lead = pd.DataFrame({"op_id": chunk.ids, **{name.split(".")[1]: v for name, v in chunk.values.items()}})
    return pd.concat([lead, df], axis=1)


def design_frame(grid: Grid, chunk: Chunk, res, baselines: pd.DataFrame) -> pd.DataFrame:
    metrics = metric_columns(res.stats, res.flags, True)
    base = baselines.iloc[chunk.op_id].reset_index(drop=True)
    lead = pd.DataFrame(
        {"design_id": chunk.ids, "op_id": chunk.op_id, **{a.column: chunk.values[a.name] for a in grid.axes}}
    )
    improvements = improvement_columns(metrics, base)
    base_cols = {
        "base_" + c: base[c]
        for c in base.columns
        if c in METRIC_NAMES or c.endswith("_std") or c in ("status", "cycles")
    }
    return pd.concat([lead, metrics, improvements, pd.DataFrame(base_cols)], axis=1)


def _metadata(cfg: Config, grid: Grid, device: str) -> dict:
    import warp

    return {
        "config": cfg.to_dict(),
        "config_hash": sweep_hash(cfg),
        "pistonnes_version": __version__,
        "warp_version": warp.config.version,
        "device": device,
        "precision": cfg.solver.precision,
        "axes": _metadata_axes(grid),
        "mode": grid.mode,
    }


def _metadata_axes(grid: Grid) -> list[dict]:
    return [dict(name=a.name, column=a.column, kind=a.kind, sampled=a.sampled) for a in grid.axes]


def _executor(devices: list[str], workers: int | None, capacity: int, precision: str, processes: bool = False):
    if devices[0].startswith("cuda"):
        return DeviceThreads(devices, capacity, precision)
    n = workers or available_cores()
    if n <= 1:
        return InlineCpu()
    return CpuPool(n, processes)


def _run_chunks(executor, jobs, on_done, window: int):
    """Submit jobs (an iterator of (key, Job)) keeping ``window`` in flight; call
    on_done(key, result) in submission order."""
    pending: collections.deque = collections.deque()
    jobs = iter(jobs)
    exhausted = False
    while True:
        while not exhausted and len(pending) < window:
            try:
                key, job = next(jobs)
            except StopIteration:
                exhausted = True
                break
            pending.append((key, executor.submit(job)))
        if not pending:
            return
        key, fut = pending.popleft()
        on_done(key, fut.result())


def _spans(total: int, size: int):
    return [(i, min(i + size, total)) for i in range(0, total, size)]


def run_sweep(
    cfg: Config,
    out: str | Path,
    device: str | None = None,
    chunk_size: int | None = None,
    resume: bool = False,
    workers: int | None = None,
    progress=None,
    draw_plots=None,
    processes: bool = False,
) -> SweepResult:
    """Run (or resume) the sweep of ``cfg`` into folder ``out``.

    progress(done, total) is called as designs complete; draw_plots(out) after the
    dataset is complete. On the CPU, ``workers`` threads (or, with ``processes``, worker
    processes) share the chunks. Everything that can be checked is checked before the folder is
    touched."""
    t_start = time.perf_counter()
    grid = parse_sweep(cfg)
    drives = Drives(grid, load_pressure_traces(cfg), load_speed_traces(cfg))
    drives.check_all()  # a speed the traces cannot serve fails now, not mid-run
    drives.get(0)
    devices = resolve_devices(device or cfg.solver.device)
    kind = "cuda" if devices[0].startswith("cuda") else "cpu"
    n_workers = len(devices) if kind == "cuda" else (workers or available_cores())
    size = chunk_size or default_chunk_size(grid.size, devices, n_workers)
    folder = SweepFolder(out)
    config_hash = sweep_hash(cfg)

    with folder:
        manifest = folder.read_manifest()
        if manifest is None and folder.has_foreign_results():
            raise OutputError(
                f"--out {str(folder.path)!r} holds results without a pistonnes manifest; expected an empty folder or a pistonnes sweep's"
            )
        if manifest is not None and manifest.get("config_hash") != config_hash:
            raise OutputError(
                f"--out {str(folder.path)!r} holds the results of config {manifest.get('config_hash')}; this config is {config_hash}: expected another --out"
            )
        if manifest is not None and manifest.get("complete"):
            counts = manifest.get("status_counts", {})
            if draw_plots:
                try:
                    draw_plots(folder.path)
                except OSError as exc:
                    raise _write_failed(folder, manifest, exc) from None
            return SweepResult(
                folder.path,
                grid.size,
                grid.n_ops,
                counts,
                0,
                manifest["n_chunks"],
                time.perf_counter() - t_start,
                0.0,
                0.0,
                manifest.get("device", ""),
                already_complete=True,
            )
        if manifest is not None and not resume:
            done = len(manifest.get("chunks", {}))
            raise OutputError(
                f"--out {str(folder.path)!r} holds an unfinished run of this config ({done} of {manifest['n_chunks']} chunks); expected --resume to continue it"
            )
        if manifest is not None and manifest.get("device_kind") != kind:
            raise OutputError(
                f"--out {str(folder.path)!r} was started on {manifest.get('device_kind')}; expected --device {manifest.get('device_kind')} to resume it (results differ by device)"
            )
        if manifest is None:
            folder.clear_results()
            manifest = dict(
                format=FORMAT,
                config_hash=config_hash,
                n_designs=grid.size,
                n_ops=grid.n_ops,
                chunk_size=size,
                n_chunks=len(_spans(grid.size, size)),
                chunks={},
                baselines=None,
                complete=False,
                device_kind=kind,
            )
            folder.reset_staging()
            folder.write_manifest(manifest)
        else:
            size = manifest["chunk_size"]  # a resumed run keeps its chunking, hence its files
            folder.reset_staging()
            folder.remove_orphans({f for c in manifest["chunks"].values() for f in c["files"]})

        solver = cfg.solver
        compile_s = warm_kernels(solver, devices[0], cfg.absorber.enabled)
        executor = _executor(devices, workers, size, solver.precision, processes)
        description = executor.description
        meta = _metadata(cfg, grid, description)
        units = parameter_units(grid)
        integrate_s = 0.0
        total = grid.n_ops + (grid.size if cfg.absorber.enabled else 0)
        done_work = 0
        window = 2 * executor.workers
        chunks_run = 0
        try:
            # phase 1: baselines
            if manifest["baselines"] is None:
                frames = []

                def baseline_done(chunk, res):
                    nonlocal integrate_s, done_work
                    frames.append(baseline_frame(grid, chunk, res))
                    integrate_s += res.run_s
                    done_work += len(chunk.ids)
                    if progress:
                        progress(done_work, total)

                # each chunk is expanded once and travels with its job to the writer
                chunks = (grid.op_chunk(*span) for span in _spans(grid.n_ops, size))
                jobs = ((c, Job(build_batch(grid, c, drives), solver, False)) for c in chunks)
                _run_chunks(executor, jobs, baseline_done, window)
                baselines = pd.concat(frames, ignore_index=True)
                folder.write_baselines(to_arrow(baselines, meta, units))
                manifest["baselines"] = {"rows": len(baselines)}
                folder.write_manifest(manifest)
            else:
                baselines = folder.read_baselines().to_pandas()
                done_work += grid.n_ops
            baselines = baselines.set_index("op_id", drop=False).sort_index()

            # phase 2: designs
            spans = _spans(grid.size, size)
            todo = [k for k in range(len(spans)) if str(k) not in manifest["chunks"]]
            done_work += sum(manifest["chunks"][k]["rows"] for k in manifest["chunks"]) if cfg.absorber.enabled else 0

            def design_done(key, res):
                nonlocal integrate_s, done_work, chunks_run
                k, chunk = key
                frame = (
                    design_frame(grid, chunk, res, baselines)
                    if res is not None
                    else _baseline_rows(grid, chunk, baselines)
                )
                files = folder.write_chunk(k, to_arrow(frame, meta, units))
                counts = frame["status"].astype(str).value_counts().to_dict()
                manifest["chunks"][str(k)] = {"files": files, "rows": len(frame), "status": counts}
                folder.write_manifest(manifest)
                chunks_run += 1
                if res is not None:
                    integrate_s += res.run_s
                    done_work += len(frame)
                if progress:
                    progress(done_work, total)

            chunks = ((k, grid.chunk(*spans[k])) for k in todo)
            if cfg.absorber.enabled:
                jobs = (((k, c), Job(build_batch(grid, c, drives), solver, True)) for k, c in chunks)
                _run_chunks(executor, jobs, design_done, window)
            else:
                for k, c in chunks:
                    design_done((k, c), None)
            executor.close()
            counts: dict[str, int] = collections.Counter()
            for c in manifest["chunks"].values():
                counts.update(c["status"])
            manifest["status_counts"] = dict(counts)
            manifest["complete"] = True
            manifest["device"] = description
            folder.write_manifest(manifest)
            t_plots = time.perf_counter()
            if draw_plots:
                draw_plots(folder.path)
            plots_s = time.perf_counter() - t_plots
        except OSError as exc:
            executor.close(cancel=True)
            raise _write_failed(folder, manifest, exc) from None
        except BaseException:
            executor.close(cancel=True)
            raise
        return SweepResult(
            folder.path,
            grid.size,
            grid.n_ops,
            dict(counts),
            chunks_run,
            len(spans) - len(todo),
            time.perf_counter() - t_start,
            integrate_s,
            compile_s,
            description,
            plots_s=plots_s,
        )


def _write_failed(folder: SweepFolder, manifest: dict, exc: OSError) -> OutputError:
    done = len(manifest["chunks"])
    return OutputError(
        f"writing into --out {str(folder.path)!r} failed: {exc.strerror or exc}; the {done} completed chunk(s) are kept: "
        "expected room to write; free some and rerun with --resume"
    )


def _baseline_rows(grid: Grid, chunk: Chunk, baselines: pd.DataFrame) -> pd.DataFrame:
    """Without an absorber a design is its operating point: its rows are the baseline's."""
    base = baselines.iloc[chunk.op_id].reset_index(drop=True).drop(columns=["op_id"])
    for a in grid.axes:
        base = base.drop(columns=[a.column])
    lead = pd.DataFrame(
        {"design_id": chunk.ids, "op_id": chunk.op_id, **{a.column: chunk.values[a.name] for a in grid.axes}}
    )
    return pd.concat([lead, base], axis=1)
