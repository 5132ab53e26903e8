"""The ``pistonnes`` command line.

Every error that is the user's to fix ends as one line on stderr, ``pistonnes: error:
...``, exit status 2, with nothing written into the results folder. The library raises
typed errors (pistonnes.errors) worded for Python; this module words those that name a
flag (``--out``, ``--resume``, ``--device``) for the command line (cli_message).
``PISTONNES_TUNING`` (a kernel tuning spec, speed only) is honoured here and recorded in
every file written. The words of ``pistonnes sweep``'s summary and interrupt line are in
pistonnes.cli.sweep_text.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from pistonnes import __version__
from pistonnes.cli.executor_flags import add_executor_flags, executor_options
from pistonnes.cli.options import check_output_dir, tuning_from_environment
from pistonnes.cli.sweep_text import stopped_text, sweep_summary
from pistonnes.config.plots import MAX_BEST_N
from pistonnes.errors import (
    ChunkSizeMismatch,
    ConfigMismatch,
    DeviceKindMismatch,
    FolderBusy,
    ForeignResults,
    OutputError,
    PistonnesError,
    UnfinishedSweep,
    WorkersLost,
    WriteFailed,
)

EXIT_USAGE = 2


def _default_out(config_path: str | None, prefix: str = "") -> Path:
    stem = Path(config_path).stem if config_path else "default"
    return Path("results") / f"{prefix}{stem}"


def _config(path: str | None):
    from pistonnes.io.config import load_config, load_config_file

    return load_config(None) if path is None else load_config_file(path)


def cmd_run(args) -> int:
    from pistonnes.io.parquet import write_frame
    from pistonnes.plots.run import draw_run_figures, evaluation_windows
    from pistonnes.solver.kernel_tuning import tuning_metadata
    from pistonnes.solver.provenance import run_provenance
    from pistonnes.solver.single import cycle_frame, drive_frame, history_frame, run_single

    cfg = _config(args.config)
    tuning = tuning_from_environment()
    out = check_output_dir(Path(args.out) if args.out else _default_out(args.config, "run-"))
    run = run_single(cfg, device=args.device, stride=args.history_stride, tuning=tuning)
    meta = run_provenance(cfg, cfg.hash(), run.device, tuning_metadata(run.tuning, run.device.startswith("cuda")))
    drive, history, cycles = drive_frame(run.drive), history_frame(run), cycle_frame(run)
    try:
        write_frame(drive, out / "drive.parquet", meta)
        write_frame(history, out / "history.parquet", meta)
        write_frame(run.metrics, out / "metrics.parquet", meta)
        write_frame(cycles, out / "cycles.parquet", meta)
        draw_run_figures(history, drive, cfg.to_dict(), out / "plots", evaluation_windows(run.metrics), cycles)
    except OSError as exc:
        raise OutputError(
            f"writing into --out {str(out)!r} failed: {exc.strerror or exc}; expected room and permission to write there"
        ) from None
    if not args.quiet:
        print(summary_text(run, out))
    return 0


def summary_text(run, out: Path) -> str:
    """What ``pistonnes run`` prints: each metric of the config's model (each pendulum's
    with several) per model, mean ± std over the evaluation cycles, and the improvement
    in each criterion (the metrics table's, pistonnes.model.metrics)."""
    from pistonnes.model.metrics import criteria

    lines = [
        f"pistonnes run: {run.config.speed.speed_rpm:g} rpm on {run.device}, {run.config.solver.eval_cycles} evaluation cycles; tables in {out}/, figures in {out}/plots/"
    ]
    m = run.metrics
    header = f"  {'metric':18s}" + "".join(f"{model:>24s}" for model in m["model"])
    lines.append(header)
    for name, unit in run.config.row_model.metrics:
        cells = []
        for _, row in m.iterrows():
            v, s = row[name], row[name + "_std"]
            cells.append("n/a".rjust(24) if v != v else f"{v:.4g} ± {s:.2g}".rjust(24))
        lines.append(f"  {name:18s}" + "".join(cells) + f"  {unit}")
    lines.append("  status            " + "".join(f"{s:>24s}" for s in m["status"].astype(str)))
    if "dV_severity_top" in m:
        row = m.iloc[-1]
        parts = []
        for name in criteria():
            dv, se = row["dV_" + name], row["dV_" + name + "_se"]
            parts.append(f"{name} n/a" if dv != dv else f"{name} {dv:+.1f} ± {se:.1f} %")
        lines.append(f"  improvement ({m.iloc[0]['model']} -> {row['model']}, +: better): " + ", ".join(parts))
    return "\n".join(lines)


def cmd_sweep(args) -> int:
    """``pistonnes sweep``. SIGINT and SIGTERM stop it between chunks (the chunks in
    flight finish and are recorded) or between figures of the maps, and at once before
    its chunks begin (imports, kernel compilation); it ends with one line saying what was
    kept and the command that continues it, exit status 130 (SIGINT) or 143 (SIGTERM). A
    second signal ends it at once, with the same line (pistonnes.cli.interrupts)."""
    import signal
    import threading

    from pistonnes.cli.interrupts import StopOnSignal, exit_status
    from pistonnes.cli.progress import Progress
    from pistonnes.errors import ConfigError, SweepCancelled

    progress = Progress(enabled=not args.quiet)
    phase = ["starting"]  # the phase of the last progress report
    cancel = threading.Event()
    drawn = []  # the maps' DrawnMaps, for the summary
    drawing = []  # the drawing workers started as the integration begins (plots.drawing_pool)
    cfg = out = None

    def report(p):
        if cancel.is_set() and p.phase == "maps":  # stopped as the dataset was completed
            raise KeyboardInterrupt
        phase[0] = p.phase
        progress(p)

    def figure_done(done: int, total: int) -> None:
        if cancel.is_set():  # between figures: never while a drawing worker is being started
            raise KeyboardInterrupt
        progress.figures(done, total)

    def draw(folder):
        drawn.append(_draw_sweep_plots(folder, figure_done, drawing[0] if drawing else None))

    def draw_ahead(n_figures: int) -> None:
        from pistonnes.plots.drawing_pool import DrawingPool, drawing_workers

        if workers := drawing_workers(n_figures):
            drawing.append(DrawingPool(workers))

    def at_once(signum):
        for pool in drawing:
            pool.end_now()
        progress.close()
        print(f"pistonnes: interrupted again, stopped at once: {stopped_text(out, args)}", file=sys.stderr, flush=True)

    def interrupted() -> int:
        progress.close()
        print(f"pistonnes: interrupted: {stopped_text(out, args)}", file=sys.stderr)
        return exit_status(stop.signum or signal.SIGINT)

    interruptible = lambda: phase[0] == "starting"  # noqa: E731
    stop = StopOnSignal(cancel, interruptible, lambda signum: progress.stopping(), at_once)
    try:  # around the handlers too: a signal may come while they are being set
        with stop:
            from pistonnes.io.config import locate_later_error
            from pistonnes.sweep.scan import run_sweep  # numpy, pandas, Warp: a second or two, interruptible

            cfg = _config(args.config)
            tuning = tuning_from_environment()
            out = check_output_dir(Path(args.out) if args.out else _default_out(args.config))
            result = run_sweep(
                cfg,
                out,
                executor=args.executor,
                executor_options=executor_options(args),
                device=args.device,
                chunk_size=args.chunk_size,
                resume=args.resume,
                workers=args.workers,
                progress=report,
                cancel=cancel,
                tuning=tuning,
                draw_plots=None if args.no_plots else draw,
                plots_ahead=draw_ahead,
            )
    except (SweepCancelled, KeyboardInterrupt):
        return interrupted()
    except Exception as exc:
        if stop.signum is not None:  # what the interrupt left behind (cut short inside an import, say)
            return interrupted()
        if isinstance(exc, ConfigError):
            raise (locate_later_error(cfg, exc) if cfg is not None else exc) from None
        raise
    finally:
        progress.close()
        for pool in drawing:  # idle once the maps are drawn; ended at once otherwise
            pool.close(kill=not drawn)
    if not args.quiet:
        print(sweep_summary(result, drawn[-1] if drawn else None, args.no_plots))
        print(_best_lines(result.out))
    return 0


def _best_lines(folder: Path) -> str:
    """The top lines of ``pistonnes best`` for a finished sweep, the robust and default
    designs re-evaluated on fresh starts (nothing without an absorber)."""
    from pistonnes.analysis.best import best_from_folder, best_text
    from pistonnes.errors import QueryError

    try:
        b = best_from_folder(folder)
    except QueryError as exc:
        return f"  best: {exc}"
    return best_text(_reevaluated(folder, b, None, short=True), folder=folder, short=True)


def _reevaluated(folder: Path, b, device: str | None, short: bool = False):
    """``b`` with its picks re-evaluated on fresh starts (sweep.reevaluate), or as it is
    with the reason where that cannot be done (a device or trace missing here, say)."""
    import dataclasses

    from pistonnes.sweep.reevaluate import reevaluate_best

    try:
        return reevaluate_best(folder, b, device=device, short=short)
    except PistonnesError as exc:
        return dataclasses.replace(b, not_reevaluated=str(exc))


def _draw_sweep_plots(folder: Path, on_figure=None, pool=None):
    from pistonnes.plots.sweep import draw_from_folder

    # one process per core (plots.sweep), or the workers started ahead
    return draw_from_folder(folder, workers=0, on_figure=on_figure, pool=pool)


def cmd_reproduce(args) -> int:
    from pistonnes.studies.reproduction.report import write_report

    default = Path("results") / ("reproduce-reduced" if args.reduced else "reproduce")
    out = check_output_dir(Path(args.out) if args.out else default)
    work = check_output_dir(Path(args.work) if args.work else default)
    write_report(
        out,
        work,
        device=args.device,
        reduced=args.reduced,
        log=(lambda *a: None) if args.quiet else print,
        plot_workers=0,
        tuning=tuning_from_environment(),
        sets=args.sets,
    )
    return 0


def cmd_plot(args) -> int:
    from pistonnes.io.dataset import finished_metadata
    from pistonnes.plots.sweep import draw_from_folder

    folder = Path(args.dir)
    maps, slices = plot_request(args, finished_metadata(folder)["axes"])
    drawn = draw_from_folder(folder, workers=0, maps=maps, slices=slices, metrics=args.metric)
    if not args.quiet:
        names = ", ".join(p.name for p in drawn.paths) if len(drawn.paths) <= 3 else ""
        where = f"in {folder}/plots/" + (f": {names}" if names else "") if drawn.paths else f"({drawn.reason})"
        print(f"pistonnes plot: {len(drawn.paths)} figure(s) {where}")
    return 0


def plot_request(args, axes: list[dict]) -> tuple[list | None, dict | None]:
    """The map (--x, --y) and slice (--slice K=V ...) that ``pistonnes plot`` asks for,
    checked against the dataset's axes; None for what is not asked (the [plots] of the
    dataset's last run, the default maps)."""
    from pistonnes.errors import QueryError

    columns = [a["column"] for a in axes]
    grid = [a["column"] for a in axes if not a["sampled"]]
    sampled = [a["column"] for a in axes if a["sampled"]]
    names = ", ".join(columns)
    if (args.x is None) != (args.y is None):
        given, missing = ("--x", "--y") if args.x is not None else ("--y", "--x")
        raise QueryError(f"{given} without {missing}: expected both (the map's axes), or neither")
    maps = None
    if args.x is not None:
        for flag, column in (("--x", args.x), ("--y", args.y)):
            if column not in columns:
                raise QueryError(f"{flag} {column}: not a swept axis of this dataset; expected one of {names}")
        if args.x == args.y:
            raise QueryError(f"--x {args.x} --y {args.y}: expected two different axes of {names}")
        held = [c for c in sampled if c not in (args.x, args.y)]
        if held:
            raise QueryError(
                f"--x {args.x} --y {args.y} would hold the sampled axis {held[0]}, which has no grid; expected {held[0]} as --x or --y"
            )
        maps = [(args.x, args.y)]
    slices = {}
    for item in args.slice or []:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise QueryError(f"--slice {item}: expected AXIS=VALUE, AXIS one of {', '.join(grid)}")
        if key not in columns:
            raise QueryError(f"--slice {item}: {key} is not a swept axis of this dataset; expected one of {names}")
        if key in sampled:
            raise QueryError(
                f"--slice {item}: {key} is sampled and cannot be held; expected one of the grid axes {', '.join(grid)}"
            )
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not math.isfinite(value):
            raise QueryError(f"--slice {item}: expected a finite number in the unit of {key}")
        slices[key] = value
    return maps, slices or None


def cmd_best(args) -> int:
    from pistonnes.analysis.best import best_from_folder, best_text

    folder = Path(args.dir)
    b = best_from_folder(folder, metric=args.metric, n=args.n)
    if not args.no_reevaluate:
        b = _reevaluated(folder, b, args.device)
    print(best_text(b, folder=folder))
    return 0


def cli_message(exc: PistonnesError, command: str) -> str:
    """An error's message in the command line's words: ``pistonnes sweep``'s folder
    errors name --out, --resume and --device; everything else is the library's message."""
    if command == "sweep" and isinstance(exc, WorkersLost):
        return f"executor {exc.executor!r}: {exc.reason}; the chunks completed are kept: expected live workers, then --resume to complete the sweep"
    if command != "sweep" or not isinstance(exc, OutputError) or exc.folder is None:
        return str(exc)
    out = f"--out {exc.folder!r}"
    if isinstance(exc, FolderBusy):
        return (
            f"{out} is in use by a running pistonnes sweep ({exc.holder}); expected a folder no other sweep is writing"
        )
    if isinstance(exc, ForeignResults):
        return f"{out} holds results without a pistonnes manifest; expected an empty folder or a pistonnes sweep's"
    if isinstance(exc, ConfigMismatch):
        return f"{out} {exc.what()}: expected {exc.same()}, or another --out"
    if isinstance(exc, UnfinishedSweep):
        return f"{out} holds an unfinished run of this config ({exc.chunks_done} of {exc.chunks_total} chunks); expected --resume to continue it"
    if isinstance(exc, ChunkSizeMismatch):
        return f"--chunk-size {exc.asked}: {out} was started with chunks of {exc.started} design{'s' if exc.started != 1 else ''}, and a resumed sweep keeps its chunking; expected --chunk-size {exc.started} or none"
    if isinstance(exc, DeviceKindMismatch):
        return f"{out} was started on {exc.started_on}; expected --device {exc.started_on} to resume it (results differ by device)"
    if isinstance(exc, WriteFailed):
        return f"writing into {out} failed: {exc.reason}; the {exc.chunks_done} completed chunk(s) are kept: expected room to write; free some and rerun with --resume"
    return str(exc)


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors as one line like every other error of the tool."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"pistonnes: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from pistonnes.config.plots import CRITERIA

    parser = _Parser(
        prog="pistonnes",
        description="Piston slap with a pendulum nonlinear energy sink: single runs and design sweeps.",
    )
    parser.add_argument("--version", action="version", version=f"pistonnes {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser(
        "run", help="integrate one design and its 2-DOF baseline; write drive, history, metrics and plots"
    )
    p.add_argument("config", nargs="?", help="TOML config (default: the embedded default)")
    p.add_argument("--out", help="results folder (default: results/run-<config name>)")
    p.add_argument("--device", choices=None, help="auto | cpu | cuda | cuda:N (default: the config's [solver] device)")
    p.add_argument("--history-stride", type=int, default=None, help="keep every n-th step in history.parquet")
    p.add_argument("--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("sweep", help="scan designs over the [sweep] axes; write a Parquet dataset and its maps")
    p.add_argument("config", nargs="?", help="TOML config with a [sweep] section (default: the embedded default sweep)")
    p.add_argument("--out", help="results folder (default: results/<config name>)")
    p.add_argument(
        "--device", help="auto | cpu | cuda | cuda:N (default: the config's; auto takes every GPU, else the CPU)"
    )
    p.add_argument("--chunk-size", type=int, help="designs per kernel launch (default: per device)")
    p.add_argument("--workers", type=int, help="CPU workers (default: one per core)")
    add_executor_flags(p, warm_for="for the next sweep", ended_with="the sweep")
    p.add_argument("--resume", action="store_true", help="continue an interrupted sweep in --out")
    p.add_argument("--no-plots", action="store_true", help="skip the maps (pistonnes plot DIR draws them later)")
    p.add_argument("--quiet", action="store_true", help="no progress display, no summary")
    p.set_defaults(func=cmd_sweep, parser=p)

    p = sub.add_parser("reproduce", help="rerun the seed's study and the open questions; write reproduction.md")
    p.add_argument(
        "--out", help="folder of the report (default: results/reproduce, or results/reproduce-reduced with --reduced)"
    )
    p.add_argument("--work", help="folder of the studies' results (default: as --out's default)")
    p.add_argument("--device", help="auto | cpu | cuda | cuda:N")
    p.add_argument("--reduced", action="store_true", help="four values per axis and three cycles (the CI size)")
    p.add_argument(
        "--sets",
        type=int,
        metavar="R",
        help="replicate sets, set j with [solver] start_seed = j; a verdict that differs between them is undecided (default: 3, or 2 with --reduced)",
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("plot", help="redraw a finished sweep's maps from its dataset, or any map and slice of it")
    p.add_argument("dir", help="results folder of a finished sweep")
    p.add_argument("--x", metavar="AXIS", help="one map, of this axis across (with --y; default: the [plots] maps)")
    p.add_argument("--y", metavar="AXIS", help="and this axis up")
    p.add_argument(
        "--slice",
        action="append",
        metavar="AXIS=VALUE",
        help="hold AXIS at VALUE (in its unit; the nearest swept value is drawn); repeatable",
    )
    p.add_argument(
        "--metric", action="append", choices=CRITERIA, help="criterion drawn (default: every one); repeatable"
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser(
        "best", help="the best designs of a finished sweep per operating point, at every one, and the default"
    )
    p.add_argument("dir", help="results folder of a sweep")
    p.add_argument(
        "--metric", default="severity_top", help="criterion whose improvement ranks the designs (default: severity_top)"
    )
    p.add_argument("--n", type=int, default=3, help="designs listed per operating point (default: 3)")
    p.add_argument(
        "--no-reevaluate",
        action="store_true",
        help="the search's values alone: skip integrating the picks again on fresh starts (a few designs)",
    )
    p.add_argument(
        "--device",
        help="where the picks are integrated again: auto | cpu | cuda | cuda:N (default: cpu if the sweep ran there, else auto)",
    )
    p.set_defaults(func=cmd_best)

    from pistonnes.cli.service import register

    register(sub)  # serve, token, submit, jobs, fetch

    from pistonnes.cli import robust as cli_robust

    cli_robust.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    for flag in ("history_stride", "chunk_size", "workers", "n", "resamples"):
        value = getattr(args, flag, None)
        if value is not None and value < 1:
            parser.error(f"--{flag.replace('_', '-')} {value}: expected an integer >= 1")
    if getattr(args, "n", None) is not None and args.n > MAX_BEST_N:
        parser.error(f"--n {args.n}: expected an integer from 1 to {MAX_BEST_N:,} (designs listed per operating point)")
    if getattr(args, "device", None) is not None:
        from pistonnes.config import device_name

        expected = device_name(args.device)
        if expected:
            parser.error(f"--device {args.device!r}: expected {expected}")
    try:
        return args.func(args)
    except PistonnesError as exc:
        print(f"pistonnes: error: {cli_message(exc, args.command)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("pistonnes: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
