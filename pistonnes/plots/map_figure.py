"""One map figure of a sweep (plots.sweep makes the tasks and draws them): a panel per
criterion of the improvement ΔV over two swept axes (cells of a grid, points of sampled
designs) or along one (ΔV ± 2 se), one diverging colour scale, the categories of designs
without a value, a panel of the 2-DOF baseline's level of the first criterion and, where
the dataset has it (a sweep with an absorber), a last panel of the designs' NES capture
probability (``capture_probability``: the share of their starts whose pendulum was locked
at the window's end; docs/model.md, "NES capture"), which says where the improvement
comes from a captured pendulum. Built with matplotlib's object API (``Figure``); the
panels themselves are plots.map_panels'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure

from pistonnes.model.display import decimals, display, label, number, shown, value_se
from pistonnes.plots.map_panels import (
    CAPTURE_CMAP,
    CATEGORIES,
    CMAP,
    FAILED,
    MAX_GRID_TICKED,
    NO_VALUE,
    VALUE,
    capture_line_panel,
    capture_scale,
    category,
    cell_edges,
    grid_panel,
    grid_ticks,
    is_,
    legend_handles,
    levels,
    line_panel,
    log_axis,
    norm,
    scatter_panel,
)

NCOLS = 3  # panels per figure row (4 where that leaves fewer empty: 4 or 7 panels)
CAPTURE = "capture_probability"


@dataclass(frozen=True)
class MapTask:
    """One figure: ``kind`` "grid" (cells), "scatter" (sampled designs) or "line" (ΔV
    along ``x``; ``y`` None); ``held``: axis -> swept value drawn, ``targets``: axis ->
    value asked for; ``digits``: axis -> decimals of its display values."""

    kind: str
    rows: pd.DataFrame
    x: str
    y: str | None
    metrics: tuple[str, ...]
    held: dict[str, float]
    targets: dict[str, float]
    digits: dict[str, int]
    units: dict
    path: Path
    sampled: frozenset = frozenset()


def laid_out(fig: Figure) -> Figure:
    """``fig`` with its constrained layout done once and then fixed: savefig would
    otherwise lay it out and draw it twice (once to lay out, once to render), measuring
    every text and resampling every image twice."""
    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
        fig.set_layout_engine(None)
    return fig


def _named(column: str, units: dict) -> str:
    d = display(column, units)
    return f"{d.name} {d.symbol}".rstrip()


def _held_text(task: MapTask) -> str:
    parts = []
    for column, value in task.held.items():
        d = display(column, task.units)
        text = f"{_named(column, task.units)} = {number(value * d.scale, task.digits[column])} {d.unit}".rstrip()
        target = task.targets.get(column)
        if target is not None and not np.isclose(value, target):
            text += f" (nearest to {number(target * d.scale, decimals([target * d.scale], 3))})"
        parts.append(text)
    return ", ".join(parts)


def _title(task: MapTask) -> str:
    what = _named(task.x, task.units) + (f" × {_named(task.y, task.units)}" if task.y else "")
    where = _held_text(task)
    return f"Improvement of the absorber over the 2-DOF piston: {what}" + (f"\nat {where}" if where else "")


CAPTION = (
    "ΔV = 100 (V_2-DOF − V_3-DOF) / V_2-DOF [%] per criterion V, against the 2-DOF piston at the same operating "
    "point; + = better. "
)
DRAWN = {
    "grid": "One cell per design, coloured by its own value: nothing is interpolated.",
    "scatter": "One point per sampled design: nothing is interpolated.",
    "line": "One marker per design; lines join neighbouring grid values.",
}


CAPTURE_CAPTION = (
    "\nNES capture: the share of a design's starts ([solver] replicates) whose pendulum was locked into a "
    "periodic orbit at the window's end."
)


def _columns(n: int) -> int:
    """Panels per row for n panels: NCOLS, or one more where that leaves fewer empty."""
    if n <= NCOLS:
        return max(n, 1)
    return min((NCOLS, NCOLS + 1), key=lambda c: (-n % c, c))


def _has_capture(rows: pd.DataFrame) -> bool:
    """Whether the designs have a capture probability to map (a dataset of a sweep with
    an absorber, written since the column exists)."""
    return CAPTURE in rows and bool(np.isfinite(rows[CAPTURE].to_numpy(dtype=float)).any())


def _capture_panel(ax, task: MapTask, x, y, xs, ys, index) -> set[str]:
    """The designs' capture probability [0-1] over the same cells, points or line as
    the ΔV panels, on its own scale (plots.map_panels.capture_scale: a band per share that
    k starts can give, so one start shows locked or not). Nothing is hatched: it is a
    count of starts, not a mean with a standard error; only a design that itself failed
    is masked (its baseline does not change whether its pendulum locked). Returns the
    categories drawn, for the legend."""
    rows = task.rows
    p = rows[CAPTURE].to_numpy(dtype=float)
    status = rows["status"].astype(object).to_numpy() if "status" in rows else np.full(len(rows), "ok", object)
    failed = ~np.isin(status, ("ok", "unsettled"))
    has = np.isfinite(p) & ~failed
    cat = np.where(has, CATEGORIES.index(VALUE), CATEGORIES.index(FAILED)).astype(np.int8)
    starts = int(rows["replicates"].max()) if "replicates" in rows and len(rows) else 1  # an int column, never null
    what = f"share of {starts} starts locked at the end" if starts > 1 else "locked at the window's end (one start)"
    ax.set_title(f"NES capture probability\n({what})", fontsize=10)
    present = {VALUE} if has.any() else set()
    present |= {FAILED} if (~has).any() else set()
    if task.kind == "line":
        capture_line_panel(ax, x, p, cat, joined=not _sampled(task, task.x))
        _axis(ax, "x", task.x, xs, task, not _sampled(task, task.x))
        ax.set_ylabel("capture probability", fontsize=9)
        return present
    scale, ticks = capture_scale(starts)
    logx, logy = log_axis(xs), log_axis(ys)
    sig = np.ones(len(p), dtype=bool)  # nothing to hatch
    if task.kind == "grid":
        grid_panel(ax, x, y, xs, ys, p, cat, sig, scale, logx, logy, index=index, cmap=CAPTURE_CMAP)
    else:
        scatter_panel(ax, x, y, p, cat, sig, scale, logx, logy, cmap=CAPTURE_CMAP)
    _axis(ax, "x", task.x, xs, task, not _sampled(task, task.x))
    _axis(ax, "y", task.y, ys, task, not _sampled(task, task.y))
    # below its panel: a bar beside it would widen its column in every row of the figure
    mappable = ScalarMappable(norm=scale, cmap=CAPTURE_CMAP)
    bar = ax.figure.colorbar(mappable, ax=ax, ticks=ticks, location="bottom", shrink=0.9, aspect=30, pad=0.02)
    if starts == 1:
        bar.set_ticklabels(["0: not locked", "1: locked"])
    else:
        shown_ticks = ticks[::2] if len(ticks) > 6 else ticks
        bar.set_ticks(shown_ticks, labels=[f"{t:.2g}" for t in shown_ticks])  # 1/3 as 0.33
    bar.set_label("capture probability", fontsize=9)
    bar.ax.tick_params(labelsize=8)
    return present


def _codes(rows: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray]:
    """A status column as (code a design, -1 where unknown; the labels)."""
    if column not in rows:
        return np.full(len(rows), -1), np.array([], dtype=object)
    values = rows[column]
    if isinstance(values.dtype, pd.CategoricalDtype):
        return values.cat.codes.to_numpy(), values.cat.categories.to_numpy(dtype=object)
    codes, labels = pd.factorize(values)
    return codes, np.asarray(labels, dtype=object)


def _no_value_category(rows: pd.DataFrame) -> np.ndarray:
    """Per design, the category it is drawn in where it has no value (failed, unsettled
    or undefined): decided once for each of the few distinct (status, baseline status)
    pairs, then looked up by design."""
    (s, s_labels), (b, b_labels) = _codes(rows, "status"), _codes(rows, "base_status")
    own = np.concatenate([[None], s_labels]).astype(object)  # code + 1: code -1 is None
    base = np.concatenate([[None], b_labels]).astype(object)
    pairs = np.arange(len(own) * len(base))  # every (own, baseline) pair of labels
    each = category(own[pairs // len(base)], base[pairs % len(base)], np.zeros(len(pairs), bool))
    codes = np.array([CATEGORIES.index(c) for c in each], dtype=np.int8)  # a few pairs
    return codes[(s + 1) * len(base) + (b + 1)]


def _extremes(values) -> np.ndarray:
    """The smallest and largest finite ΔV of the panels (``values``: one array a
    criterion, NaN where no value), all a colour scale needs (plots.map_panels.levels),
    without a copy of every value."""
    out = []
    for v in values:
        if v.size:
            low, high = np.fmin.reduce(v), np.fmax.reduce(v)  # NaN ignored
            if not (np.isfinite(low) and np.isfinite(high)):  # an infinity (or all NaN): the slow way
                v = v[np.isfinite(v)]
                low, high = (v.min(), v.max()) if v.size else (np.nan, np.nan)
            out += [low, high]
    return np.asarray(out, dtype=float)


def _metric_arrays(rows: pd.DataFrame, metric: str, why: np.ndarray | None = None):
    """dV [%], its se [%], significant (unknown counts as not) and category per design
    (its code in plots.map_panels.CATEGORIES); ``why``: the category of each design without
    a value (_no_value_category)."""
    dv = rows[f"dV_{metric}"].to_numpy(dtype=float)
    se = rows[f"dV_{metric}_se"].to_numpy(dtype=float) if f"dV_{metric}_se" in rows else np.full(len(dv), np.nan)
    sig = rows[f"dV_{metric}_significant"].astype("boolean").to_numpy(dtype=bool, na_value=False)
    why = _no_value_category(rows) if why is None else why
    cat = why.copy()
    cat[np.isfinite(dv)] = CATEGORIES.index(VALUE)
    return dv, se, sig, cat


def _axis(ax, which: str, column: str, values: np.ndarray, task: MapTask, ticks: bool) -> None:
    """Label an axis with its display name and unit; ticks at the grid values, rounded."""
    axis = ax.xaxis if which == "x" else ax.yaxis
    (ax.set_xlabel if which == "x" else ax.set_ylabel)(label(column, task.units), fontsize=9)
    grid = np.unique(values)
    if ticks and len(grid) <= MAX_GRID_TICKED:
        grid_ticks(axis, grid, [number(v, task.digits[column]) for v in grid])


def figure(task: MapTask) -> Figure:
    """A panel per criterion, one ΔV colour scale (its bar says that the panels share
    it), the baseline's level of the first criterion in the panel after them, a legend
    of the marks."""
    rows = task.rows
    base_metric = task.metrics[0] if f"base_{task.metrics[0]}" in rows else None
    capture = _has_capture(rows)
    n = len(task.metrics) + (base_metric is not None) + capture
    ncols = _columns(n)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(4.3 * ncols + 1.3, 3.5 * nrows + 1.9), dpi=110, layout="constrained")
    panels = list(fig.subplots(nrows, ncols, squeeze=False).ravel())
    x = shown(task.x, rows[task.x], task.units)
    y = shown(task.y, rows[task.y], task.units) if task.y else None
    xs, ys = np.unique(x), np.unique(y) if task.y else None  # the grid values, once a figure
    index = (np.searchsorted(xs, x), np.searchsorted(ys, y)) if task.kind == "grid" else None
    why = _no_value_category(rows)
    arrays = {m: _metric_arrays(rows, m, why) for m in task.metrics}
    edges = levels(_extremes(a[0] for a in arrays.values()))  # dV is NaN where there is no value
    scale = norm(edges)
    present: set[str] = set()
    for ax, metric in zip(panels, task.metrics, strict=False):
        dv, se, sig, cat = arrays[metric]
        n_of = {c: int(np.count_nonzero(is_(cat, c))) for c in NO_VALUE}
        present |= {c for c, k in n_of.items() if k} | ({VALUE} if is_(cat, VALUE).any() else set())
        counts = [f"{k} {c}" for c, k in n_of.items() if k]
        ax.set_title(display(metric).name + (f"  ({', '.join(counts)})" if counts else ""), fontsize=10)
        if task.kind == "line":
            line_panel(ax, x, dv, se, cat, sig, joined=not _sampled(task, task.x))
            _axis(ax, "x", task.x, xs, task, not _sampled(task, task.x))
            ax.set_ylabel("ΔV [%]  (+ better)", fontsize=9)
            continue
        logx, logy = log_axis(xs), log_axis(ys)
        if task.kind == "grid":
            grid_panel(ax, x, y, xs, ys, dv, cat, sig, scale, logx, logy, index=index)
        else:
            scatter_panel(ax, x, y, dv, cat, sig, scale, logx, logy)
        _axis(ax, "x", task.x, xs, task, not _sampled(task, task.x))
        _axis(ax, "y", task.y, ys, task, not _sampled(task, task.y))
    metric_axes = panels[: len(task.metrics)]
    if task.kind != "line":
        bar = fig.colorbar(ScalarMappable(norm=scale, cmap=CMAP), ax=metric_axes, ticks=edges, shrink=0.9, aspect=30)
        bar.set_label("ΔV [%]  (+ better: blue)" + _shared(len(metric_axes)), fontsize=9)
        bar.ax.tick_params(labelsize=8)
    else:
        _share_y(metric_axes)
    if base_metric is not None:
        _baseline_panel(panels[len(task.metrics)], task, base_metric, x, y)
    if capture:
        present |= _capture_panel(panels[n - 1], task, x, y, xs, ys, index)
    for ax in panels[n:]:
        ax.set_visible(False)
    fig.suptitle(_title(task), fontsize=11)
    n_cells = len(xs) * len(ys) if task.kind == "grid" else 0
    handles = legend_handles(task.kind, present, n_cells)
    fig.legend(
        [h for h, _ in handles],
        [t for _, t in handles],
        loc="outside lower center",
        ncol=2,
        fontsize=8,
        frameon=False,
        title=CAPTION + DRAWN[task.kind] + (CAPTURE_CAPTION if capture else ""),
        title_fontsize=8,
    )
    return fig


def _shared(n: int) -> str:
    """What the ΔV colour bar adds where ``n`` panels share it: that their colours
    compare directly (nothing for a single panel)."""
    return f"\none colour scale for all {n} ΔV panels" if n > 1 else ""


def _sampled(task: MapTask, column: str) -> bool:
    """A sampled axis: its values are scattered, not a grid to tick at."""
    return column in task.sampled


def _share_y(axes) -> None:
    """One y range over the line panels, so their ΔV compare at a glance."""
    lows, highs = zip(*(ax.get_ylim() for ax in axes), strict=True)
    for ax in axes:
        ax.set_ylim(min(lows), max(highs))


def _varies(rows: pd.DataFrame, column: str, other: str | None) -> bool:
    """Whether ``column`` changes along a slice's other axis with axis ``other`` held:
    whether some value of ``other`` comes with two values of ``column`` or more (NaN one
    of them), counted as distinct (other, column) pairs against distinct values of
    ``other``."""
    values, _ = pd.factorize(rows[column], use_na_sentinel=False)
    if not other:
        return bool(len(values) and values.max() > 0)
    held, _ = pd.factorize(rows[other], use_na_sentinel=False)
    pairs = held.astype(np.int64) * (int(values.max(initial=0)) + 1) + values
    return len(np.unique(pairs)) > int(held.max(initial=-1)) + 1


def _baseline_panel(ax, task: MapTask, metric: str, x: np.ndarray, y: np.ndarray | None) -> None:
    """The 2-DOF baseline's level of ``metric`` over the slice, ± 1 se: what the
    percentages are of. Text where it is one value, a line along the axis it changes
    with, cells where it changes with both."""
    rows = task.rows
    d = display(metric)
    base = rows[f"base_{metric}"].to_numpy(dtype=float) * d.scale
    if f"base_{metric}_std" in rows and "base_cycles" in rows:
        se = rows[f"base_{metric}_std"].to_numpy(dtype=float) / np.sqrt(rows["base_cycles"].to_numpy(dtype=float))
        se = se * d.scale
    else:
        se = np.full(len(rows), np.nan)
    along = [c for c, other in ((task.x, task.y), (task.y, task.x)) if c and _varies(rows, f"base_{metric}", other)]
    ax.set_title(f"2-DOF baseline: {d.name}\n(what ΔV is a percentage of)", fontsize=10)
    if not along:
        ax.set_axis_off()
        value = "no value (the baseline failed)" if not np.isfinite(base[0]) else value_se(base[0], se[0])
        if np.isfinite(base[0]) and not np.isfinite(se[0]):
            value += " (one cycle: no se)"
        ax.text(
            0.5,
            0.5,
            f"{d.symbol or d.name} = {value} {d.unit}\n(mean ± se over the evaluation cycles)",
            ha="center",
            va="center",
            fontsize=10,
            transform=ax.transAxes,
            wrap=True,
        )
        return
    if len(along) == 1:
        column = along[0]
        t = x if column == task.x else y
        order = np.argsort(t, kind="stable")
        t, b, s = t[order], base[order], se[order]
        _, first = np.unique(t, return_index=True)
        ax.errorbar(t[first], b[first], yerr=s[first], fmt="-o", color="0.2", ms=4, capsize=3)
        _axis(ax, "x", column, t, task, not _sampled(task, column))
        ax.set_ylabel(f"{d.symbol or d.name} [{d.unit}]" if d.unit else d.symbol or d.name, fontsize=9)
        ax.grid(alpha=0.3)
        return
    xs, ys = np.unique(x), np.unique(y)
    z = np.full((len(ys), len(xs)), np.nan)
    z[np.searchsorted(ys, y), np.searchsorted(xs, x)] = base
    logx, logy = log_axis(xs), log_axis(ys)
    mesh = ax.pcolormesh(cell_edges(xs, logx), cell_edges(ys, logy), np.ma.masked_invalid(z), cmap="viridis")
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    _axis(ax, "x", task.x, x, task, True)
    _axis(ax, "y", task.y, y, task, True)
    bar = ax.figure.colorbar(mesh, ax=ax, shrink=0.9)
    bar.set_label(f"{d.symbol or d.name} [{d.unit}]" if d.unit else d.symbol or d.name, fontsize=9)
