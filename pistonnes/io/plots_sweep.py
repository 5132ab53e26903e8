"""Contour maps of a sweep's improvements (after the seed's figs. 10-14).

Each map shows, in one panel per criterion, the improvement of the absorber over the
2-DOF baseline, %ΔV = (V_2dof − V_3dof)/V_2dof·100 [%] (positive = better), over two
swept axes: x horizontal, y vertical, every other swept axis held at one value. Colours
are diverging and symmetric around 0 (blue = better, red = worse); where |ΔV| is under
two standard errors the map is hatched (open circles on scattered maps). A design that
is not ok (diverged, not converged, outside the bore) has no value: its cell is left
grey and marked ×, never drawn as a number.

The optional ``[plots]`` section of the config chooses the maps (``pistonnes.io.plot_spec``,
validated when the config loads, without matplotlib).
Figures are built with matplotlib's object API (``Figure``), as in ``plots_run``. The
command line draws a sweep's figures in worker processes, one per core (``workers=0``):
drawing (text layout and rasterising, about a second a figure) would otherwise take longer
than a GPU's sweep. Called from Python the default is to draw in-process, since spawned
workers re-import a calling script that has no ``if __name__ == "__main__"`` guard.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import re
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ..errors import OutputError
from ..host import available_cores
from .atomic import save_figure
from .parquet import read_metadata
from .plot_spec import CRITERIA, PLOT_KEYS, PREFERRED_MAPS, SPEED, MapSpec, plot_spec  # noqa: F401 (re-exported)

NCOLS = 3  # panels per figure row
CMAP = "RdBu"  # low (worse) red, high (better) blue
MISSING_COLOR = "0.85"  # background left where there is no value
MARK = "0.3"  # colour of hatching and markers
DIMENSIONLESS = ("1", "-")  # units written [-] on axes, left out of titles


# --- drawing ------------------------------------------------------------------------


def draw_from_folder(folder: Path, workers: int = 1) -> list[Path]:
    """Draw the maps of the sweep in ``folder`` (its ``designs/`` dataset) into
    ``folder/plots``; return the PNG paths. ``workers`` as for draw_sweep_maps."""
    folder = Path(folder)
    parts = sorted((folder / "designs").glob("*.parquet"))
    if not parts:
        raise OutputError(
            f"{str(folder / 'designs')!r} holds no Parquet files; expected the dataset of a pistonnes sweep"
        )
    meta = read_metadata(parts[0])
    columns = [a["column"] for a in meta["axes"]] + [
        f"dV_{m}{s}" for m in CRITERIA for s in ("", "_se", "_significant")
    ]
    designs = pd.read_parquet(folder / "designs", columns=columns)
    return draw_sweep_maps(designs, meta["config"], meta["axes"], meta["units"], folder / "plots", workers)


def draw_sweep_maps(
    designs: pd.DataFrame, config: dict, axes: list[dict], units: dict, out_dir: Path, workers: int = 1
) -> list[Path]:
    """Write one PNG per (map, slice) of ``plot_spec(config, axes)`` into ``out_dir``.

    ``designs``: one row per design, with the axis columns (in their units, ``units``
    maps column -> unit) and per criterion M ``dV_M`` [%], ``dV_M_se`` [%] and
    ``dV_M_significant`` (null where the design is not ok). Grid maps are filled
    contours, maps with a sampled axis are triangulated, and a map with one value along
    x or y is a line of ΔV ± 2 se. Returns the paths written. ``workers``: processes
    drawing at once, at most one per figure (1, the default: drawn in this process;
    0: one per core).
    """
    sampled = {a["column"] for a in axes if a["sampled"]}
    tasks = [
        (rows, spec, held, units, bool(sampled & {spec.x, spec.y}), Path(out_dir) / _file_name(spec, held))
        for spec in plot_spec(config, axes)
        for held, rows in _slices(designs, spec)
    ]
    workers = min(len(tasks), workers if workers > 0 else available_cores())
    if workers < 2:
        return [_draw_map(task) for task in tasks]
    # spawn, not fork: the parent may hold a CUDA context and Warp's threads
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        return list(pool.map(_draw_map, tasks))


def _draw_map(task) -> Path:
    """Draw and save one figure: (rows, spec, held, units, scattered, path) -> path."""
    rows, spec, held, units, scattered, path = task
    return save_figure(_map_figure(rows, spec, held, units, scattered), path)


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


def _file_name(spec: MapSpec, held: dict[str, float]) -> str:
    """``map_X-Y[_at_A-a_B-b].png``: letters, digits, '.', '_' and '-' only."""
    name = f"map_{spec.x}-{spec.y}"
    if held:
        name += "_at_" + "_".join(f"{c}-{v:g}" for c, v in held.items())
    return re.sub(r"[^A-Za-z0-9._-]", "", name) + ".png"


def _label(column: str, units: dict) -> str:
    unit = units.get(column, "")
    return f"{column} [{'-' if unit in DIMENSIONLESS else unit}]" if unit else column


def _title(spec: MapSpec, held: dict[str, float], units: dict) -> str:
    parts = []
    for column, value in held.items():
        unit = units.get(column, "")
        text = f"{column} = {value:g} {'' if unit in DIMENSIONLESS else unit}".rstrip()
        target = spec.held.get(column)
        if target is not None and not np.isclose(value, target):
            text += f" (nearest to {target:g})"
        parts.append(text)
    where = " at " + ", ".join(parts) if parts else ""
    return f"Improvement over the 2-DOF baseline, {spec.x} × {spec.y}{where}"


def _values(rows: pd.DataFrame, metric: str) -> pd.DataFrame:
    """dV [%], its se [%] and not_sig (1.0 where there is a value not shown significant,
    0.0 where significant, NaN where there is no value) of ``metric``, beside the rows'
    axes. An unknown significance (no standard error, e.g. one evaluation cycle) is
    drawn as not significant."""
    dv = rows[f"dV_{metric}"].to_numpy(dtype=float)
    flag = rows[f"dV_{metric}_significant"].astype("boolean")
    known = ~flag.isna().to_numpy()
    significant = np.zeros(len(rows), dtype=bool)
    significant[known] = flag[known].to_numpy(dtype=bool)
    not_sig = np.where(np.isfinite(dv), np.where(significant, 0.0, 1.0), np.nan)
    return rows.assign(dV=dv, se=rows[f"dV_{metric}_se"].to_numpy(dtype=float), not_sig=not_sig)


def _levels(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Contour levels [%] symmetric around 0, covering every finite value, with a middle
    (white) band around 0 so that "no change" is not drawn as better or worse; and the
    colour-bar ticks (multiples of the band width)."""
    finite = np.abs(values[np.isfinite(values)])
    vmax = finite.max() if finite.size and finite.max() > 0 else 1.0
    ticks = MaxNLocator(nbins=5).tick_values(0.0, vmax)
    step = ticks[1] - ticks[0]
    k = math.ceil(vmax / step - 0.5)
    return step * (np.arange(-k - 1, k + 1) + 0.5), step * np.arange(-k, k + 1)


def _map_figure(rows: pd.DataFrame, spec: MapSpec, held: dict[str, float], units: dict, scattered: bool) -> Figure:
    """The figure of one slice: a panel per criterion (three per row, unused ones hidden)."""
    n = len(spec.metrics)
    ncols = min(n, NCOLS)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(5.0 * ncols, 4.0 * nrows + 0.8), dpi=110, layout="constrained")
    panels = fig.subplots(nrows, ncols, squeeze=False).ravel()
    single = {c: float(rows[c].iloc[0]) for c in (spec.x, spec.y) if rows[c].nunique() < 2}
    line = bool(single)
    for ax, metric in zip(panels, spec.metrics, strict=False):
        v = _values(rows, metric)
        missing = int(v["dV"].isna().sum())
        ax.set_title(metric + (f"  ({missing} not ok)" if missing else ""), fontsize=10)
        if line:
            _line_panel(ax, v, spec, metric, units)
        else:
            ax.set_facecolor(MISSING_COLOR)
            (_scattered_panel if scattered else _grid_panel)(fig, ax, v, spec, metric)
            ax.set_xlabel(_label(spec.x, units))
            ax.set_ylabel(_label(spec.y, units))
    for ax in panels[n:]:
        ax.set_visible(False)
    fig.suptitle(_title(spec, held | single, units), fontsize=12, wrap=True)
    if line:
        note = "Band: ΔV ± 2 se; open markers: not significant (|ΔV| < 2 se); ×: no value (design not ok)"
    else:
        marked = "open circles" if scattered else "hatched"
        note = f"{marked.capitalize()}: not significant (|ΔV| < 2 se);  grey with ×: no value (design diverged, not converged or outside the bore)"
    fig.supxlabel(note, fontsize=9, color="0.25", wrap=True)
    return fig


def _colorbar(fig: Figure, ax, mappable, ticks: np.ndarray, metric: str) -> None:
    bar = fig.colorbar(mappable, ax=ax, shrink=0.95, ticks=ticks)
    bar.set_label(f"ΔV {metric} [%]  (+ better)", fontsize=9)
    bar.ax.tick_params(labelsize=8)


def _mark_missing(ax, x: np.ndarray, y: np.ndarray) -> None:
    """× at the designs without a value, unclipped so that those on the frame show whole
    (none are drawn when there are none: an empty unclipped line upsets the constrained
    layout)."""
    if len(x):
        ax.plot(x, y, "x", color=MARK, ms=5, mew=1.0, clip_on=False)


def _grid_panel(fig: Figure, ax, v: pd.DataFrame, spec: MapSpec, metric: str) -> None:
    """Filled contour of dV on the (y rows, x columns) grid, not-significant cells hatched."""
    grid = {
        c: v.pivot(index=spec.y, columns=spec.x, values=c).sort_index().sort_index(axis=1) for c in ("dV", "not_sig")
    }
    xs, ys = grid["dV"].columns.to_numpy(dtype=float), grid["dV"].index.to_numpy(dtype=float)
    z = grid["dV"].to_numpy(dtype=float)
    if np.isfinite(z).any():
        levels, ticks = _levels(z)
        filled = ax.contourf(xs, ys, z, levels=levels, cmap=CMAP)
        hatched = ax.contourf(
            xs, ys, grid["not_sig"].to_numpy(dtype=float), levels=[0.5, 1.5], colors="none", hatches=["///"]
        )
        hatched.set_hatchcolor(MARK)
        hatched.set_hatch_linewidth(0.5)
        _colorbar(fig, ax, filled, ticks, metric)
    gx, gy = np.meshgrid(xs, ys)
    missing = ~np.isfinite(z)
    _mark_missing(ax, gx[missing], gy[missing])


def _scattered_panel(fig: Figure, ax, v: pd.DataFrame, spec: MapSpec, metric: str) -> None:
    """Triangulated filled contour of dV over scattered (x, y) designs, not-significant
    designs as open circles."""
    ok = v[v["dV"].notna()]
    if len(ok) >= 3:
        levels, ticks = _levels(ok["dV"].to_numpy())
        filled = ax.tricontourf(ok[spec.x], ok[spec.y], ok["dV"], levels=levels, cmap=CMAP)
        _colorbar(fig, ax, filled, ticks, metric)
    not_sig = ok[ok["not_sig"] == 1.0]
    ax.scatter(not_sig[spec.x], not_sig[spec.y], s=14, facecolors="none", edgecolors=MARK, linewidths=0.7)
    bad = v[v["dV"].isna()]
    _mark_missing(ax, bad[spec.x].to_numpy(), bad[spec.y].to_numpy())


def _line_panel(ax, v: pd.DataFrame, spec: MapSpec, metric: str, units: dict) -> None:
    """dV ± 2 se along whichever of x, y has several values."""
    along = spec.x if v[spec.x].nunique() > 1 else spec.y
    v = v.sort_values(along)
    t, dv, se = v[along].to_numpy(dtype=float), v["dV"].to_numpy(), v["se"].to_numpy()
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.fill_between(t, dv - 2.0 * se, dv + 2.0 * se, color="tab:blue", alpha=0.25, lw=0)
    ax.plot(t, dv, "-o", color="tab:blue", ms=4)
    not_sig = v["not_sig"].to_numpy() == 1.0
    ax.plot(t[not_sig], dv[not_sig], "o", color="tab:blue", mfc="white", ms=5)
    missing = ~np.isfinite(dv)
    _mark_missing(ax, t[missing], np.zeros(missing.sum()))
    ax.set_xlabel(_label(along, units))
    ax.set_ylabel(f"ΔV {metric} [%]  (+ better)")
    ax.grid(alpha=0.3)
