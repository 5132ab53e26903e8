"""Maps of a sweep's improvements (after the seed's figs. 10-14).

Each map shows, in one panel per criterion, the improvement of the absorber over the
2-DOF baseline, %ΔV = (V_2dof − V_3dof)/V_2dof·100 [%] (positive = better), over two
swept axes: x horizontal, y vertical, every other swept axis held at one value. A grid
map draws each design as its own cell, nothing interpolated; sampled designs are points;
a sweep of one axis, or a map with one value along x or y, is ΔV ± 2 se along the
other. One diverging colour scale per figure (blue = better, red = worse) with ticks at
its band edges; not significant (|ΔV| < 2 se) hatched, failed and unsettled designs
masked each in its own cell (plots.map_panels); labels and rounded values from model.display.
The panel after the criteria shows the 2-DOF baseline's level of the first one: what
the percentages are of; the last, where the dataset has it (a sweep with an absorber),
the designs' NES capture probability on a 0-1 scale (plots.map_figure).

The optional ``[plots]`` section of the config chooses the maps (``pistonnes.config.plots``,
validated when the config loads, without matplotlib);
``draw_from_folder`` draws any other pair or slice of a finished dataset. This module
makes one task per figure and draws them; each figure is plots.map_figure's. The command line
draws a sweep's figures in worker processes, one per core (``workers=0``), since
drawing (text layout and rasterising, a fraction of a second to a second a figure) would
otherwise take longer than a GPU's sweep; each worker ends with its parent, however the
parent ends (host.follow_parent); ``pistonnes sweep`` starts them as its integration
begins (plots.drawing_pool, ``pool``). Called from Python the default is to draw
in-process, since spawned workers re-import a calling script that has no ``if __name__
== "__main__"`` guard. ``draw_from_folder`` reads the dataset once, only the columns the
maps show, statuses as categories; a design's category is a one-byte code
(plots.map_panels.CATEGORIES).
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from pistonnes.config.plots import CRITERIA, PLOT_KEYS, PREFERRED_MAPS, SPEED, MapSpec, plot_spec  # noqa: F401 (re-exported)
from pistonnes.errors import QueryError
from pistonnes.io.atomic import save_figure
from pistonnes.io.dataset import finished_designs, finished_metadata
from pistonnes.model.display import decimals, number, shown
from pistonnes.plots.map_figure import CAPTURE, MapTask, figure, laid_out
from pistonnes.solver.host import available_cores, follow_parent, kill_workers

STARTUP_FIGURES = 2  # a spawned drawing worker starts in about the time two figures take (~1.5 s)


# --- drawing ------------------------------------------------------------------------


@dataclass(frozen=True)
class DrawnMaps:
    """The figures a call drew; where it drew none, ``reason`` says why in one line,
    for the caller to print."""

    paths: list[Path]
    reason: str = ""


STATUSES = ("status", "base_status")


def _designs_columns(
    names: list[str], axes: list[dict], metrics=CRITERIA, base_metrics=CRITERIA, errors: bool = True
) -> list[str]:
    """The columns of a designs table that the maps of ``metrics`` read (the baseline's
    level of ``base_metrics`` only: each figure's first criterion; ΔV's se only where
    ``errors``: the line of a one-axis map draws it, a map's cells do not; the capture
    probability and the starts it is a share of), of those it has."""
    wanted = [a["column"] for a in axes] + [*STATUSES, "base_cycles", "scenario", CAPTURE, "replicates"]
    for m in metrics:
        wanted += [f"dV_{m}", f"dV_{m}_significant"] + ([f"dV_{m}_se"] if errors else [])
    for m in base_metrics:
        wanted += [f"base_{m}", f"base_{m}_std"]
    return [c for c in dict.fromkeys(wanted) if c in names]


def _read_designs(designs_dir: Path, meta: dict, maps, metrics, errors: bool = True) -> pd.DataFrame:
    """The columns the maps asked for (every map shows the same criteria; the baseline
    panel the first one's level), read once through pyarrow, the statuses as categories
    (a code a design, not a Python string a design)."""
    names = pq.read_schema(sorted(designs_dir.glob("*.parquet"))[0]).names
    plots = _requested(meta["config"], maps, None, metrics).get("plots") or {}
    chosen = [str(m) for m in plots.get("metrics") or CRITERIA]  # map_tasks checks them
    columns = _designs_columns(names, meta["axes"], chosen, chosen[:1], errors)
    table = pq.read_table(designs_dir, columns=columns, read_dictionary=[c for c in STATUSES if c in columns])
    return table.to_pandas()


def draw_from_folder(
    folder: Path,
    workers: int = 1,
    maps: list[tuple[str, str]] | None = None,
    slices: dict[str, float] | None = None,
    metrics: list[str] | None = None,
    on_figure: Callable[[int, int], None] | None = None,
    pool=None,
) -> DrawnMaps:
    """Draw the maps of the finished sweep in ``folder`` (its ``designs/`` dataset and
    metadata, the [plots] its manifest records: the last run's) into ``folder/plots``.
    ``maps``, ``slices`` and ``metrics`` replace the config's ``[plots]`` maps, add to
    its slice and replace its metrics (see draw_sweep_maps); ``workers``, ``on_figure``
    and ``pool`` as there. An unfinished sweep is refused (SweepUnfinished), a folder
    without a dataset too (NotASweep)."""
    folder = Path(folder)
    designs_dir, _ = finished_designs(folder)
    meta = finished_metadata(folder)
    request = (meta["config"], meta["axes"], meta["units"], folder / "plots", maps, slices, metrics)
    tasks, reason = map_tasks(_read_designs(designs_dir, meta, maps, metrics, errors=False), *request)
    if any(task.kind == "line" for task in tasks):  # ΔV ± 2 se along a line: its se too
        tasks, reason = map_tasks(_read_designs(designs_dir, meta, maps, metrics), *request)
    return DrawnMaps(_draw_all(tasks, workers, on_figure or (lambda done, total: None), pool), reason)


def draw_sweep_maps(
    designs: pd.DataFrame,
    config: dict,
    axes: list[dict],
    units: dict,
    out_dir: Path,
    workers: int = 1,
    maps: list[tuple[str, str]] | None = None,
    slices: dict[str, float] | None = None,
    metrics: list[str] | None = None,
    on_figure: Callable[[int, int], None] | None = None,
    pool=None,
) -> DrawnMaps:
    """Write one PNG per (map, slice) of ``plot_spec`` into ``out_dir``.

    ``designs``: one row per design, with the axis columns (in their units, ``units``
    maps column -> unit), ``status`` (and ``base_status``, the baseline's) and per
    criterion M ``dV_M`` [%], ``dV_M_se`` [%], ``dV_M_significant`` (null where there is
    no value) and, for the baseline panel, ``base_M``, ``base_M_std`` and
    ``base_cycles``. Grid maps draw one cell per design (plots.map_panels), maps with a
    sampled axis one point per design, and a map with one value along x or y, or a
    sweep of one axis, ΔV ± 2 se along the other. ``maps`` ([x, y] pairs), ``slices``
    ({axis: value}, the nearest swept value is drawn; a value outside the swept ones is
    refused) and ``metrics`` override the config's ``[plots]``. ``workers``: processes
    drawing at once, at most one per figure (1, the default: drawn in this process;
    0: one per core); they end with this process, however it ends. ``on_figure(done,
    total)`` is called before the first figure and after each (for a progress display).
    ``pool``: drawing workers started ahead (plots.drawing_pool), used instead of new ones.
    Returns the paths, or no path and the reason.
    """
    tasks, reason = map_tasks(designs, config, axes, units, out_dir, maps, slices, metrics)
    return DrawnMaps(_draw_all(tasks, workers, on_figure or (lambda done, total: None), pool), reason)


def map_tasks(designs, config, axes, units, out_dir, maps=None, slices=None, metrics=None) -> tuple[list, str]:
    """The figures draw_sweep_maps would draw (``MapTask``s, picklable, drawn by
    ``figure``), or none and the reason."""
    columns = [a["column"] for a in axes]
    config = _requested(config, maps, slices, metrics)
    specs = plot_spec(config, axes)  # validates the request against the axes
    if designs.empty:
        return [], "no maps: the dataset holds no designs"
    if not any(f"dV_{m}" in designs for m in CRITERIA):
        return [], "no maps: the sweep ran without the absorber, so there is no improvement to map"
    if "scenario" in designs and designs["scenario"].nunique() > 1:
        return [], (
            "no maps: each design has a value per scenario ([sweep.scenarios]), and a cell holds one; "
            "pistonnes best and pistonnes optimize's objectives reduce over them"
        )
    if slices:
        _check_slices(designs, slices, units)
    digits = {c: decimals(shown(c, designs[c].unique(), units)) for c in columns}
    sampled = frozenset(a["column"] for a in axes if a["sampled"])
    out_dir = Path(out_dir)
    if len(columns) == 1:
        chosen = tuple(config.get("plots", {}).get("metrics", CRITERIA))
        rows = designs.sort_values(columns[0])
        name = out_dir / f"line_{columns[0]}.png"
        return [MapTask("line", rows, columns[0], None, chosen, {}, {}, digits, units, name, sampled)], ""
    if not specs:
        return [], (
            f"no maps: a map shows two axes and holds the others at one value, and the sampled axes ({', '.join(sorted(sampled))}) "
            "have no value to hold; the dataset and pistonnes best hold the results"
        )
    tasks = [
        _task(spec, held, rows, sampled, digits, units, designs, out_dir)
        for spec in specs
        for held, rows in _slices(designs, spec)
    ]
    return tasks, ""


def _requested(config: dict, maps, slices, metrics) -> dict:
    """The config with its ``[plots]`` changed as asked."""
    plots = dict(config.get("plots") or {})
    if maps is not None:
        plots["maps"] = [list(p) for p in maps]
    if slices:
        plots["slice"] = dict(plots.get("slice") or {}) | dict(slices)
    if metrics is not None:
        plots["metrics"] = list(metrics)
    return dict(config, plots=plots) if plots else config


def _check_slices(designs: pd.DataFrame, slices: dict[str, float], units: dict) -> None:
    """Refuse a slice value beyond half a step outside an axis' swept values."""
    for column, value in slices.items():
        swept = np.unique(designs[column].to_numpy(dtype=float))
        below = (swept[1] - swept[0]) / 2 if len(swept) > 1 else 0.0
        above = (swept[-1] - swept[-2]) / 2 if len(swept) > 1 else 0.0
        if not swept[0] - below <= value <= swept[-1] + above and not np.isclose(value, swept[0]):
            unit = units.get(column, "")
            unit = f" {unit}" if unit not in ("", "1", "-") else ""
            raise QueryError(
                f"slice {column} = {value:g}: outside the swept values of {column}, {swept[0]:g} to {swept[-1]:g}{unit}; "
                "expected a value within them"
            )


def _task(spec: MapSpec, held, rows, sampled, digits, units, designs, out_dir: Path) -> MapTask:
    """The figure of one slice: a line where x or y holds one value there."""
    name = _file_name(spec, held, designs)
    single = [c for c in (spec.x, spec.y) if rows[c].nunique() < 2]
    targets = {c: v for c, v in spec.held.items() if c in held}
    if single:
        along = spec.y if single == [spec.x] else spec.x
        held = held | {c: float(rows[c].iloc[0]) for c in (spec.x, spec.y) if c != along}
        rows = rows.sort_values(along)
        return MapTask("line", rows, along, None, spec.metrics, held, targets, digits, units, out_dir / name, sampled)
    kind = "scatter" if sampled & {spec.x, spec.y} else "grid"
    return MapTask(kind, rows, spec.x, spec.y, spec.metrics, held, targets, digits, units, out_dir / name, sampled)


def _draw_all(tasks: list[MapTask], workers: int, on_figure: Callable[[int, int], None], pool=None) -> list[Path]:
    """Draw every task, in this process or, where it saves time, in ``workers``
    processes (0: one per core): a spawned worker takes about as long to start as
    STARTUP_FIGURES figures take to draw, so a pool must save more than that. A pool
    started ahead (plots.drawing_pool.DrawingPool, ``pool``) draws any two figures or more."""
    on_figure(0, len(tasks))
    if pool is not None and len(tasks) >= 2:
        try:
            return [_counted(path, k, len(tasks), on_figure) for k, path in enumerate(pool.map(_draw, tasks), 1)]
        except BaseException:  # Ctrl-C, a failed figure: the workers end now, not after the queue
            pool.close(kill=True)
            raise
    workers = min(len(tasks), workers if workers > 0 else available_cores())
    if workers < 2 or len(tasks) - math.ceil(len(tasks) / workers) < STARTUP_FIGURES:
        return [_counted(_draw(task), k, len(tasks), on_figure) for k, task in enumerate(tasks, 1)]
    # spawn, not fork: the parent may hold a CUDA context and Warp's threads
    pool = cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=follow_parent,
        initargs=(os.getpid(),),
    )
    try:
        return [_counted(path, k, len(tasks), on_figure) for k, path in enumerate(pool.map(_draw, tasks), 1)]
    except BaseException:  # Ctrl-C, a failed figure: the workers end now, not after the queue
        kill_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _counted(path: Path, done: int, total: int, on_figure: Callable[[int, int], None]) -> Path:
    on_figure(done, total)
    return path


def _draw(task: MapTask) -> Path:
    return save_figure(laid_out(figure(task)), task.path)


def _nearest(values: pd.Series, target: float) -> float:
    swept = np.unique(values.to_numpy(dtype=float))
    return float(swept[np.argmin(np.abs(swept - target))])


def _slices(designs: pd.DataFrame, spec: MapSpec):
    """Yield (held values, rows) per slice of ``spec``: each held axis at its swept value
    nearest the target, once per swept value of ``spec.per``."""
    fixed = {c: _nearest(designs[c], target) for c, target in spec.held.items()}
    rows = designs
    for column, value in fixed.items():
        rows = rows[rows[column] == value]
    if spec.per is None:
        yield fixed, rows
        return
    for value, group in rows.groupby(spec.per, sort=True):
        yield {spec.per: float(value)} | fixed, group


def _file_name(spec: MapSpec, held: dict[str, float], designs: pd.DataFrame) -> str:
    """``map_X-Y[_at_A-a_B-b].png``, each held value rounded as few digits as keep the
    axis' swept values apart (in the dataset's unit); letters, digits, '.', '_', '-'."""
    name = f"map_{spec.x}-{spec.y}"
    if held:
        name += "_at_" + "_".join(f"{c}-{number(v, decimals(designs[c].unique()))}" for c, v in held.items())
    return re.sub(r"[^A-Za-z0-9._-]", "", name) + ".png"
