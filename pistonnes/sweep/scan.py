"""``run_sweep``: a design-space scan from config to Parquet dataset.

Two phases, each in chunks of designs that one job (one launch) integrates:
1. baselines: the 2-DOF piston at every operating point (op_id), written to
   ``baselines.parquet`` once all are done;
2. designs: the 3-DOF piston with absorber for every design, each chunk's rows
   (pistonnes.sweep.tables) written as Parquet parts and recorded in the manifest as
   they land (pistonnes.io.manifest).
Chunks run on an executor (pistonnes.sweep.executors); an interrupted or cancelled sweep
resumes at the first unrecorded chunk and gives the same dataset.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pistonnes.config import Config, check_plots, without
from pistonnes.config.plots import figure_count
from pistonnes.errors import ExecutorError, SweepCancelled, WriteFailed
from pistonnes.io.dataset import SweepFolder
from pistonnes.io.manifest import Manifest, open_sweep
from pistonnes.io.parquet import to_arrow
from pistonnes.io.traces import load_pressure_traces, load_speed_traces
from pistonnes.solver.devices import remote_devices, resolve_devices
from pistonnes.solver.host import available_cores
from pistonnes.solver.kernel_tuning import resolve_tuning, tuning_metadata
from pistonnes.solver.provenance import run_provenance
from pistonnes.sweep.batches import Drives, build_batch, drive_limited
from pistonnes.sweep.chunk_runs import Cancelled, close_behind, end_executor, run_chunks, span, spans
from pistonnes.sweep.executors import (
    DEFAULT_EXECUTOR,
    Executor,
    Job,
    check_executor,
    create_executor,
    executor_faults,
    runs_elsewhere,
    warm_kernels,
)
from pistonnes.sweep.grid import Grid, parse_sweep
from pistonnes.sweep.progress import (
    NOMINAL_STEPS_S,
    ProgressClock,
    SweepProgress,
    Work,
    inverse_rpm_sum,
    mean_inverse_rpm,
)
from pistonnes.sweep.tables import _baseline_rows, baseline_tables, design_tables, parameter_units, scenario_metadata

GPU_CHUNK = 1 << 18  # enough threads to fill an H100 several times over
CPU_CHUNK_MAX = 4096
# what does not change a sweep's numbers: where it runs, pistonnes run's history stride,
# and the maps ([plots]: a finished dataset is redrawn with another one)
HASH_IGNORES = ("solver.device", "solver.history_stride", "plots")


def sweep_settings(cfg: Config) -> dict:
    """What defines a sweep's results: the resolved config without HASH_IGNORES (stored in
    the manifest, compared setting by setting on resume)."""
    return without(cfg.to_dict(), HASH_IGNORES)


def sweep_hash(cfg: Config) -> str:
    """Hash of what defines a sweep's results: the config without HASH_IGNORES."""
    return cfg.hash(ignore=HASH_IGNORES)


def default_chunk_size(n_designs: int, devices: list[str], workers: int, replicates: int = 1) -> int:
    """Designs a chunk: GPU_CHUNK (CPU_CHUNK_MAX) batch rows at most, each design's
    ``replicates`` being rows of its own."""
    if devices[0].startswith("cuda"):
        return max(1, GPU_CHUNK // replicates)
    return int(min(max(1, CPU_CHUNK_MAX // replicates), max(16, math.ceil(n_designs / (4 * workers)))))


@dataclass
class SweepResult:
    """What run_sweep did: the folder, the dataset's size and status counts, the chunks
    run now and those found done, the designs this run integrated, and times [s]: the
    whole call (``wall_s``), integrating and writing the baselines and designs (``work_s``:
    from the first chunk submitted to the dataset complete, so without start-up, kernel
    compilation and maps), the kernels summed over workers (``integrate_s``), compiling
    or loading them (``compile_s``), writing the Parquet files and the manifest
    (``write_s``, part of ``work_s``), drawing the maps (``plots_s``); ``faults``: the
    executor's (executors.executor_faults: chunks rerun, actors and nodes lost), also in
    the manifest and the files' metadata as ``executor_faults``."""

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
    tuning: dict = field(default_factory=dict)  # pistonnes.tuning of this run's files
    work_s: float = 0.0  # integrating and writing, baselines and designs [s], part of wall_s
    designs_run: int = 0  # designs integrated by this run (not those found done)
    write_s: float = 0.0  # writing Parquet files and the manifest [s], part of wall_s
    faults: dict = field(default_factory=dict)  # the executor's faults (executors.NO_FAULTS's keys)


def _metadata(cfg: Config, grid: Grid, device: str, tuning: dict) -> dict:
    meta = run_provenance(
        cfg,
        sweep_hash(cfg),
        device,
        tuning,
        model=cfg.model.name,  # '3dof' one pendulum, '4dof' two, ..., '2dof' the baseline alone
        absorbers=cfg.n_absorbers if cfg.absorber.enabled else 0,
        axes=_metadata_axes(grid),
        mode=grid.mode,
    )
    return {**meta, **({"scenarios": scenario_metadata(grid)} if grid.scenarios is not None else {})}


def _metadata_axes(grid: Grid) -> list[dict]:
    return [dict(name=a.name, column=a.column, kind=a.kind, sampled=a.sampled) for a in grid.axes]


@dataclass
class _Plan:
    """A sweep checked and ready to run: nothing written yet."""

    cfg: Config
    grid: Grid
    drives: Drives
    devices: list[str]
    executor_name: str | None  # None: an Executor instance, the caller's
    executor: Executor | None
    executor_options: dict
    workers: int | None
    chunk_size: int
    tuning: object
    tuning_meta: dict
    n_workers: int  # jobs the executor runs at once
    remote: bool  # its workers run elsewhere and load the kernels there (executors.runs_elsewhere)

    @property
    def kind(self) -> str:
        return "cuda" if self.devices[0].startswith("cuda") else "cpu"


def _plan(config, executor, tuning, device, chunk_size, workers, executor_options) -> _Plan:
    """Everything that can be checked before the folder is touched: the config and its
    sweep, the traces against every swept speed, the devices, the executor, the tuning."""
    from pistonnes.io.config import load_config

    cfg = config if isinstance(config, Config) else load_config(config)
    tuning = resolve_tuning(tuning)
    grid = parse_sweep(cfg)  # checks the sweep against the config (it may come from Python)
    check_plots(cfg)
    drives = Drives(grid, load_pressure_traces(cfg), load_speed_traces(cfg))
    drives.check_all()  # a speed the traces cannot serve fails now, not mid-run
    drives.get(0)
    options = dict(executor_options or {})
    if executor is None or isinstance(executor, str):
        name, instance = executor or DEFAULT_EXECUTOR, None
        remote = runs_elsewhere(check_executor(name, options))  # an unknown name or option fails now
    elif isinstance(executor, Executor):
        name, instance, remote = None, executor, runs_elsewhere(executor)
    else:
        raise ExecutorError(
            f"executor = {type(executor).__name__}: expected a registered executor's name or an Executor instance"
        )
    requested = device or cfg.solver.device
    devices = remote_devices(requested, name or type(executor).__name__) if remote else resolve_devices(requested)
    cuda = devices[0].startswith("cuda")
    n_workers = executor.workers if instance is not None else len(devices) if cuda else (workers or available_cores())
    size = chunk_size or drive_limited(
        grid, default_chunk_size(grid.size, devices, n_workers, cfg.solver.replicates), "cuda" if cuda else "cpu"
    )
    return _Plan(
        cfg,
        grid,
        drives,
        devices,
        name,
        instance,
        options,
        workers,
        size,
        tuning,
        tuning_metadata(tuning, cuda),
        n_workers,
        remote,
    )


def run_sweep(
    config,
    out: str | Path,
    *,
    executor: str | Executor | None = None,
    resume: bool = False,
    progress: Callable[[SweepProgress], None] | None = None,
    cancel: threading.Event | None = None,
    tuning=None,
    device: str | None = None,
    chunk_size: int | None = None,
    workers: int | None = None,
    executor_options: dict | None = None,
    draw_plots: Callable[[Path], None] | None = None,
    plots_ahead: Callable[[int], None] | None = None,
) -> SweepResult:
    """Run (or resume) the sweep of ``config`` into folder ``out``; returns a SweepResult.

    config: a Config, or what pistonnes.load_config reads (a path, TOML text, a dict).
    executor: a registered executor's name ('local', the default, or 'processes'), or an
        Executor instance (left open: it is the caller's), which must run jobs on
        ``device``'s kind of device.
    resume: continue an unfinished sweep in ``out`` (without it, one is refused).
    progress: called with a SweepProgress after each chunk and at the start of each phase.
    cancel: a threading.Event; once set, no chunk starts, those running finish and are
        recorded, and SweepCancelled is raised, the folder left resumable (complete, its
        maps not drawn, where those running were the last).
    tuning: a pistonnes.kernels.Tuning or its spec (speed only; recorded in every file).
    device: 'auto' | 'cpu' | 'cuda' | 'cuda:N' (default: the config's [solver] device).
    chunk_size: designs per job (default: per device); workers: CPU workers (default:
        one per core); executor_options: the named executor's own options.
    draw_plots: called with the folder once the dataset is complete (the maps phase).
    plots_ahead: called once, as the integration begins, with the number of figures the
        maps will draw (config.plots.figure_count): to start drawing workers while the
        kernels run (plots.drawing_pool). Called only where the kernels leave host cores
        free (CUDA, or fewer CPU workers than cores), not for a dataset already complete.

    Everything that can be checked is checked before the folder is touched; the errors
    are typed (pistonnes.errors): ConfigError, DeviceError, ExecutorError, TuningError,
    and for the folder ForeignResults, ConfigMismatch, UnfinishedSweep,
    DeviceKindMismatch, FolderBusy and WriteFailed (docs/api.md)."""
    t_start = time.perf_counter()
    plan = _plan(config, executor, tuning, device, chunk_size, workers, executor_options)
    grid = plan.grid
    with SweepFolder(out) as folder:
        manifest = open_sweep(
            folder,
            config=sweep_settings(plan.cfg),
            config_hash=sweep_hash(plan.cfg),
            device_kind=plan.kind,
            n_designs=grid.size,
            n_ops=grid.n_ops,
            chunk_size=plan.chunk_size,
            n_chunks=len(spans(grid.size, plan.chunk_size)),
            resume=resume,
            tuning=plan.tuning_meta,
            chunk_size_asked=chunk_size,
            plots=plan.cfg.plots.to_dict(),
            ignored=HASH_IGNORES,
        )
        run = _SweepRun(plan, folder, manifest, progress, cancel, t_start)
        if manifest.complete:
            plots_s = run.draw(draw_plots)
            return SweepResult(
                folder.path,
                grid.size,
                grid.n_ops,
                manifest.data.get("status_counts", {}),
                0,
                manifest.n_chunks,
                time.perf_counter() - t_start,
                0.0,
                0.0,
                manifest.data.get("device", ""),
                already_complete=True,
                plots_s=plots_s,
                tuning=manifest.data.get("tuning", {}),
            )
        return run.run(draw_plots, plots_ahead)


class _SweepRun:
    """One run of a sweep in its locked folder: the two phases, the maps, and the
    records, progress reports and cancel checks between chunks."""

    def __init__(self, plan: _Plan, folder: SweepFolder, manifest: Manifest, progress, cancel, t_start: float):
        self.plan, self.grid, self.folder, self.manifest = plan, plan.grid, folder, manifest
        self.progress = progress
        self.cancelled = cancel.is_set if cancel is not None else (lambda: False)
        self.t_start = t_start
        cfg = plan.cfg
        work = Work.of(cfg.solver, cfg.absorber.enabled, self.grid.size, self.grid.n_ops, mean_inverse_rpm(self.grid))
        nominal = NOMINAL_STEPS_S[plan.kind] * plan.n_workers
        self.clock = ProgressClock(
            self.grid.size, manifest.n_chunks, self.grid.n_ops, work, nominal, plan.n_workers, t0=t_start
        )
        self.baselines_done = self.grid.n_ops if manifest.baselines_done else 0
        self.integrate_s = 0.0
        self.write_s = 0.0
        self.chunks_run = 0
        self.base_replicates: pd.DataFrame | None = None  # op-major, with [solver] replicates k >= 2

    def report(self, phase: str) -> None:
        if self.progress:
            m = self.manifest
            self.progress(self.clock(phase, m.rows_done(), m.chunks_done, self.baselines_done, m.status_counts()))

    def draw(self, draw_plots) -> float:
        """The maps phase: draw_plots(folder) once the dataset is complete; seconds it took."""
        if not draw_plots:
            return 0.0
        t0 = time.perf_counter()
        self.report("maps")
        try:
            draw_plots(self.folder.path)
        except OSError as exc:
            raise WriteFailed(str(self.folder.path), exc.strerror or str(exc), self.manifest.chunks_done) from None
        self.report("maps")
        return time.perf_counter() - t0

    def figures(self) -> int:
        """The figures the maps phase will draw: none without an absorber (no
        improvement to map) or with scenarios (a value a scenario, not a cell)."""
        cfg, grid = self.plan.cfg, self.grid
        if not cfg.absorber.enabled or (grid.scenarios is not None and grid.scenarios.n > 1):
            return 0
        n_values = {a.column: len(a.values) for a in grid.axes if a.values is not None}
        return figure_count(cfg.to_dict(), _metadata_axes(grid), n_values)

    def run(self, draw_plots, plots_ahead=None) -> SweepResult:
        plan, manifest = self.plan, self.manifest
        skipped = manifest.chunks_done
        size = manifest.chunk_size  # a resumed run keeps its chunking, hence its files
        solver = plan.cfg.solver
        # the kernels load where the chunks run: here, before the workers start (they
        # find them in Warp's cache), or in a remote executor's own workers
        compile_s = 0.0 if plan.remote else warm_kernels(solver, plan.devices[0], plan.cfg.model, plan.tuning)
        owned = plan.executor_name is not None
        if owned:
            runner = create_executor(
                plan.executor_name,
                devices=plan.devices,
                workers=plan.workers,
                capacity=size * solver.replicates,  # batch rows: each design a row a replicate
                precision=solver.precision,
                tuning=plan.tuning,
                **plan.executor_options,
            )
        else:
            runner = plan.executor
        if plan.remote:
            try:
                compile_s = runner.warm_kernels(solver, plan.cfg.model)
            except BaseException:
                end_executor(runner, owned, None, cancel=True)
                raise
        self.runner, self.window = runner, 2 * runner.workers
        self.meta = _metadata(plan.cfg, self.grid, runner.description, plan.tuning_meta)
        self.units = parameter_units(self.grid)
        closing = None
        try:
            self.report("baselines")
            # after the first report (a signal now stops between chunks), and only where
            # the kernels leave host cores free: on a CPU sweep of every core the workers'
            # start would only slow the kernels (benchmarks/RESULTS.md, host path)
            free = plan.kind == "cuda" or self.plan.n_workers < available_cores()
            if draw_plots and plots_ahead and free:
                plots_ahead(self.figures())
            t_work = time.perf_counter()
            self.clock.start_work(manifest.rows_done(), manifest.baselines_done)
            baselines = self.baselines(size)
            self.clock.start_designs()
            self.report("designs")
            designs_before = manifest.rows_done()
            try:
                self.designs(size, baselines)
            except Cancelled:
                # a stop that came as the last chunks ran: every chunk is kept, so the
                # dataset is complete and written so (``best`` reads it); no maps
                if manifest.chunks_done == manifest.n_chunks:
                    manifest.finish(runner.description, executor_faults(runner))
                raise
            # every chunk is in: its faults asked before the executor ends, while the maps
            # are drawn (a cluster's disconnect takes a few tenths of a second, a Ray
            # instance's end seconds)
            faults = executor_faults(runner)
            closing = close_behind(runner) if owned else None
            counts = manifest.finish(runner.description, faults)
            work_s = time.perf_counter() - t_work
            plots_s = self.draw(draw_plots)
            if closing is not None:
                closing.result()
        except Cancelled:
            end_executor(runner, owned, closing, cancel=False)
            raise SweepCancelled(str(self.folder.path), manifest.chunks_done, manifest.n_chunks) from None
        except OSError as exc:
            end_executor(runner, owned, closing, cancel=True)
            raise WriteFailed(str(self.folder.path), exc.strerror or str(exc), manifest.chunks_done) from None
        except BaseException:
            end_executor(runner, owned, closing, cancel=True)
            raise
        return SweepResult(
            self.folder.path,
            self.grid.size,
            self.grid.n_ops,
            dict(counts),
            self.chunks_run,
            skipped,
            time.perf_counter() - self.t_start,
            self.integrate_s,
            compile_s,
            runner.description,
            plots_s=plots_s,
            tuning=plan.tuning_meta,
            work_s=work_s,
            designs_run=manifest.rows_done() - designs_before,
            write_s=self.write_s,
            faults=faults,
        )

    def file_meta(self) -> dict:
        """The metadata of a file written now: the run's, and the executor's faults so
        far (a file written before a fault does not record it; the manifest the totals)."""
        return {**self.meta, "executor_faults": executor_faults(self.runner)}

    def baselines(self, size: int) -> pd.DataFrame:
        """Phase 1: the 2-DOF run of every operating point, written once all are done
        (or read back when a resumed run finds them), indexed by op_id."""
        grid, solver = self.grid, self.plan.cfg.solver
        replicated = solver.replicates > 1
        if self.manifest.baselines_done:
            baselines = self.folder.read_baselines().to_pandas()
            if replicated:
                self.base_replicates = self.folder.read_baseline_replicates().to_pandas()
        else:
            frames, replicate_frames = [], []

            def baseline_done(chunk, res):
                frame, replicates = baseline_tables(grid, chunk, res)
                frames.append(frame)
                replicate_frames.append(replicates)
                self.integrate_s += res.run_s
                self.baselines_done += len(chunk.ids)
                self.clock.chunk_done(self.clock.work.per_baseline * inverse_rpm_sum(grid, chunk))
                self.report("baselines")

            # each chunk is expanded once and travels with its job to the writer
            chunks = (grid.op_chunk(*span(i, grid.n_ops, size)) for i in spans(grid.n_ops, size))
            baseline = self.plan.cfg.model.baseline  # the piston alone, with the config's contact law
            jobs = ((c, Job(build_batch(grid, c, self.plan.drives, baseline), solver, baseline)) for c in chunks)
            run_chunks(self.runner, jobs, baseline_done, self.window, self.cancelled)
            baselines = pd.concat(frames, ignore_index=True)
            t0 = time.perf_counter()
            if replicated:  # before the baselines: a run that finds those done finds these
                reps = pd.concat(replicate_frames, ignore_index=True)
                self.base_replicates = reps.sort_values(["op_id", "replicate"], kind="stable", ignore_index=True)
                self.folder.write_baseline_replicates(to_arrow(self.base_replicates, self.file_meta(), self.units))
            self.folder.write_baselines(to_arrow(baselines, self.file_meta(), self.units))
            self.manifest.record_baselines(len(baselines))
            self.write_s += time.perf_counter() - t0
        return baselines.set_index("op_id", drop=False).sort_index()

    def designs(self, size: int, baselines: pd.DataFrame) -> None:
        """Phase 2: each design chunk not yet recorded, its rows written and recorded as
        it lands (in chunk order); without an absorber a design's rows are its baseline's."""
        grid, manifest = self.grid, self.manifest
        starts = spans(grid.size, size)

        def design_done(key, res):
            k, chunk = key
            replicates = None
            if res is not None:
                frame, replicates = design_tables(grid, chunk, res, baselines, self.base_replicates)
            else:
                frame = _baseline_rows(grid, chunk, baselines)
            t0 = time.perf_counter()
            meta = self.file_meta()
            rep_files = []
            if replicates is not None:  # before the designs: a chunk's files are recorded together
                rep_files = self.folder.write_chunk(k, to_arrow(replicates, meta, self.units), "replicates")
            files = self.folder.write_chunk(k, to_arrow(frame, meta, self.units))
            status = frame["status"].astype(str).value_counts().to_dict()
            manifest.record_chunk(k, files, len(frame), status, rep_files)
            self.write_s += time.perf_counter() - t0
            self.chunks_run += 1
            if res is not None:
                self.integrate_s += res.run_s
            self.clock.chunk_done(self.clock.work.per_design * inverse_rpm_sum(grid, chunk), len(frame))
            self.report("designs")

        chunks = (
            (k, grid.chunk(*span(starts[k], grid.size, size))) for k in range(len(starts)) if not manifest.is_done(k)
        )
        if self.plan.cfg.absorber.enabled:
            solver = self.plan.cfg.solver
            model = self.plan.cfg.model
            jobs = (((k, c), Job(build_batch(grid, c, self.plan.drives, model), solver, model)) for k, c in chunks)
            run_chunks(self.runner, jobs, design_done, self.window, self.cancelled)
        else:
            for k, c in chunks:
                if self.cancelled():
                    raise Cancelled
                design_done((k, c), None)
