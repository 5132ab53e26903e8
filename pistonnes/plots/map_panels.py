"""Panels of the sweep maps: one cell, point or marker per design, nothing interpolated.

A grid map draws each design as its own cell (``pcolormesh`` on edges midway between
neighbouring grid values, geometric midpoints on a logarithmic axis), so a cell is
coloured by its design's value only and a design without a value never borrows a
neighbour's. Sampled designs are points; one-axis sweeps are lines with error bars.
The marks are the same on every panel:

- colour: ΔV [%] on one diverging scale per figure, bands of equal width around a white
  one centred on 0 (blue = better, red = worse), ticks at the band edges; hatched cell or
  point, open marker on a line: not significant (|ΔV| < 2 se, or no se with one
  evaluation cycle); on a grid of more than MAX_HATCHED_CELLS cells, where cells are
  too small to hatch, a not-significant cell is faded instead (a white veil);
- a small dot at every grid point (up to MAX_MARKED_POINTS of them; beyond, the cells
  show the grid and the fills alone say which cells have no value);
- grey cell with ×: *failed*, the design or its 2-DOF baseline diverged, did not
  converge or left the bore;
- sand cell with △: *unsettled*, the design or its baseline had not reached a
  stationary state within its warm-up;
- light cell with ∅: no value although both ran (the baseline's criterion is zero).

A figure's capture panel (``capture_scale``) paints its cells, points or line the same
way, on its own sequential scale: the NES capture probability, from 0 (no start locked)
to 1 (every start locked), in bands of one start each (1/k with k starts, tenths beyond
ten starts). It is a count of starts, not a mean over correlated cycles, so it has no
standard error to hatch and no baseline to compare with: failed designs alone are
masked there (a design's own failure; its baseline's does not change whether its
pendulum locked).

Inputs are arrays already in their display units (model.display); no pandas here.
"""

from __future__ import annotations

import math

import matplotlib as mpl
import numpy as np
from matplotlib import colormaps
from matplotlib.collections import PatchCollection
from matplotlib.colors import BoundaryNorm, ListedColormap, to_rgba
from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Rectangle
from matplotlib.textpath import text_to_path
from matplotlib.ticker import FuncFormatter, Locator, NullLocator

CMAP = colormaps["RdBu"]  # low (worse) red, high (better) blue
# capture probability: light (no start locked) to dark green (every start locked), its
# lightest end kept off white, which is a grid point without a design
CAPTURE_CMAP = ListedColormap(colormaps["Greens"](np.linspace(0.18, 0.92, 256)), name="capture")
MAX_CAPTURE_BANDS = 10  # with more starts than this the capture scale has bands of a tenth
MARK = "0.25"  # hatching and markers
HATCH = "///"
VALUE, FAILED, UNSETTLED, UNDEFINED = "value", "failed", "unsettled", "undefined"
NO_VALUE = (FAILED, UNSETTLED, UNDEFINED)
FILL = {FAILED: "0.62", UNSETTLED: "#e4cf96", UNDEFINED: "0.9"}
MARKER = {FAILED: "x", UNSETTLED: "^", UNDEFINED: "$∅$"}
MEANING = {
    FAILED: "failed: the design or its 2-DOF baseline diverged, did not converge or left the bore (no value)",
    UNSETTLED: "unsettled: the design or its baseline was not stationary within its warm-up (no value)",
    UNDEFINED: "no value: the 2-DOF baseline's criterion is zero",
}
NOT_SIGNIFICANT = "not significant: |ΔV| < 2 se (or no se: one evaluation cycle)"
NOT_SIGNIFICANT_FADED = "faded: not significant, |ΔV| < 2 se (or no se: one evaluation cycle)"
FADE = (1.0, 1.0, 1.0, 0.6)  # veil over a not-significant cell where cells are too many to hatch
MAX_HATCHED_CELLS = 600  # above this many cells a grid fades its not-significant cells instead
# (hatching draws a patch a cell: at 4,096 cells it took 5 s a figure, at 65,536 two minutes)
POINT = 30  # marker area of a sampled design [pt²]
MAX_MARKED_POINTS = 2500  # above this many cells, the cells themselves show the grid
MAX_LABELLED_TICKS = 10  # at most this many grid values are written on an axis
TICK_GAP = 0.5  # least space between two tick labels of an axis, in units of their font size
MAX_GRID_TICKED = 40  # an axis of more grid values than this takes matplotlib's round ticks
CATEGORIES = (VALUE, *NO_VALUE)  # a category's code is its index here (one byte a design)


def is_(cat: np.ndarray, c: str) -> np.ndarray:
    """Where ``cat`` (category names, or their codes in CATEGORIES) is category ``c``."""
    cat = np.asarray(cat)
    return cat == (CATEGORIES.index(c) if cat.dtype.kind in "iu" else c)


def category(status: np.ndarray, base_status: np.ndarray, has_value: np.ndarray) -> np.ndarray:
    """Per design: VALUE where it has a value, else why not (FAILED, UNSETTLED,
    UNDEFINED), from its own status and its baseline's (strings; None if unknown); a
    fixed-width string array, so that comparing it with a category is one vectorised
    operation."""
    out = np.full(len(has_value), UNDEFINED, dtype=f"<U{max(map(len, (VALUE, *NO_VALUE)))}")
    for s in (base_status, status):
        s = np.asarray(s, dtype=object)
        out[s == "unsettled"] = UNSETTLED
    for s in (base_status, status):
        s = np.asarray(s, dtype=object)
        out[(s != "ok") & (s != "unsettled") & (s != None)] = FAILED  # noqa: E711 - elementwise
    out[np.asarray(has_value, dtype=bool)] = VALUE
    return out


def levels(values: np.ndarray, per_side: int = 5) -> np.ndarray:
    """Band edges [%] of the figure's colour scale: symmetric, a white middle band
    [-h, h] around 0 (no change is neither better nor worse), bands of width 2h beyond
    it, h a round number (1, 2, 2.5 or 5 times a power of ten), about ``per_side``
    bands on each side, covering every finite value."""
    finite = np.abs(values[np.isfinite(values)])
    vmax = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
    raw = vmax / (2 * per_side + 1)
    power = 10.0 ** math.floor(math.log10(raw))
    h = power * next(m for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * power >= raw * (1 - 1e-9))
    k = max(1, math.ceil((vmax / h - 1.0) / 2.0 - 1e-9))
    outer = h * (2 * np.arange(k + 1) + 1)
    return np.concatenate([-outer[::-1], outer])


def norm(edges: np.ndarray) -> BoundaryNorm:
    return BoundaryNorm(edges, CMAP.N)


def capture_scale(starts: int) -> tuple[BoundaryNorm, np.ndarray]:
    """The capture panel's colour scale and its ticks: a band centred on each value a
    share of ``starts`` starts can take (0, 1/k, ..., 1; two bands, not locked and
    locked, for one start), or on each tenth beyond MAX_CAPTURE_BANDS starts."""
    k = int(starts) if 1 <= starts <= MAX_CAPTURE_BANDS else MAX_CAPTURE_BANDS
    ticks = np.arange(k + 1) / k
    edges = (np.arange(k + 2) - 0.5) / k
    return BoundaryNorm(edges, CAPTURE_CMAP.N), ticks


def log_axis(values: np.ndarray) -> bool:
    """Whether an axis reads better logarithmic: positive values spanning a factor 20
    or more that are at least as evenly spaced in log as in linear terms."""
    v = np.unique(values[np.isfinite(values)])
    if len(v) < 2 or v[0] <= 0 or v[-1] / v[0] < 20:
        return False
    if len(v) == 2:
        return True

    def spread(steps):
        return np.std(steps) / np.mean(steps)

    return bool(spread(np.diff(np.log(v))) <= spread(np.diff(v)))


def cell_edges(values: np.ndarray, log: bool) -> np.ndarray:
    """Edges of the cells centred on sorted distinct ``values``: midway between
    neighbours (geometrically on a log axis), the outer ones mirrored."""
    t = np.log(values) if log else np.asarray(values, dtype=float)
    if len(t) == 1:
        half = abs(t[0]) * 0.05 or 0.5
        e = np.array([t[0] - half, t[0] + half])
    else:
        mid = 0.5 * (t[1:] + t[:-1])
        e = np.concatenate([[2 * t[0] - mid[0]], mid, [2 * t[-1] - mid[-1]]])
    return np.exp(e) if log else e


class GridTicks(Locator):
    """Ticks at the grid ``values`` (sorted) labelled ``texts``, every k-th: the least k,
    at least len(values) / MAX_LABELLED_TICKS, at which no two neighbouring labels come
    closer than TICK_GAP of their font size, measured when the axis is drawn (its length
    on the canvas [px], each label's width, or height on a y axis, in the axis' font), so
    that labels such as 0.005 and 0.01 never run together on a narrow panel."""

    def __init__(self, values: np.ndarray, texts: list[str]):
        self.values = np.asarray(values, dtype=float)
        self.texts = list(texts)

    def text(self, value: float) -> str:
        """The label of the grid value nearest ``value``."""
        return self.texts[int(np.argmin(np.abs(self.values - value)))] if len(self.values) else ""

    def _extents(self, along_x: bool) -> tuple[np.ndarray, float]:
        """Each label's extent along the axis and the least gap between two [pt]."""
        size = self.axis.get_tick_params().get("labelsize", mpl.rcParams[f"{self.axis.axis_name}tick.labelsize"])
        prop = FontProperties(size=size)
        measured = [text_to_path.get_text_width_height_descent(t, prop, ismath=False) for t in self.texts]
        extents = np.array([w if along_x else h for w, h, _ in measured], dtype=float)
        return extents, TICK_GAP * prop.get_size_in_points()

    def step(self) -> int:
        """How many grid values apart the labelled ticks are, at the axis' size now."""
        n = len(self.values)
        least = max(1, math.ceil(n / MAX_LABELLED_TICKS))
        ax = getattr(self.axis, "axes", None)
        if n < 2 or ax is None:
            return least
        along_x = self.axis.axis_name == "x"
        length = (ax.bbox.width if along_x else ax.bbox.height) * 72.0 / ax.figure.dpi  # [pt]
        scale = self.axis.get_transform()
        lo, hi = scale.transform(np.reshape(self.axis.get_view_interval(), (-1, 1))).ravel()
        at = (scale.transform(self.values.reshape(-1, 1)).ravel() - lo) / (hi - lo) * length  # [pt]
        extents, gap = self._extents(along_x)
        for k in range(least, n):
            room = np.abs(np.diff(at[::k]))
            need = 0.5 * (extents[::k][:-1] + extents[::k][1:]) + gap
            if np.all(room >= need):
                return k
        return n  # one label

    def __call__(self):
        return self.values[:: self.step()]

    def tick_values(self, vmin, vmax):
        return self.values


def grid_ticks(axis, values: np.ndarray, texts: list[str]) -> None:
    """Ticks at the grid values, written as rounded: every k-th where they are many or
    their labels would run together (GridTicks)."""
    locator = GridTicks(values, texts)
    axis.set_major_locator(locator)
    axis.set_major_formatter(FuncFormatter(lambda value, _: locator.text(value)))
    axis.set_minor_locator(NullLocator())


def _markers(ax, x, y, cat, points: bool) -> None:
    if points:
        ax.plot(x[is_(cat, VALUE)], y[is_(cat, VALUE)], ".", color=MARK, ms=2.5, zorder=3)
    for c in NO_VALUE:
        where = is_(cat, c)
        if where.any():
            ax.plot(x[where], y[where], MARKER[c], color=MARK, mfc="none", ms=6, mew=1.0, zorder=3, clip_on=False)


def _as_image(xe: np.ndarray, ye: np.ndarray, log: bool, large: bool) -> bool:
    """Whether the cells on the edges xe, ye are drawn as one image: a ``large`` grid
    whose cells are evenly spaced on linear axes (as exact as a mesh, and far faster:
    1,024 x 1,024 cells); else a mesh (pcolormesh) a layer."""
    return bool(
        large and not log and np.allclose(np.diff(xe), xe[1] - xe[0]) and np.allclose(np.diff(ye), ye[1] - ye[0])
    )


def cell_colours(shape: tuple[int, int], cells: np.ndarray, dv, cat, sig, scale: BoundaryNorm, cmap=CMAP) -> np.ndarray:
    """The cells of a grid of ``shape`` (ny, nx) as one RGBA image [ny, nx, 4] of bytes,
    as the layers of a small grid are painted, from each design's cell (``cells``: its
    flat index iy * nx + ix), ΔV ``dv`` [%], category ``cat`` and significance ``sig``:
    the ΔV colour on its ``scale`` where the design has a value, the fill of its
    category where it has none, the white veil FADE over a not-significant value;
    transparent where there is no design. One image instead of three: matplotlib
    resamples and composes each image of a million cells in a tenth of a second."""
    # a colour a band: the scale's colour of a value inside each band (below the first
    # edge, each band, at or above the last), then the fills of NO_VALUE, then
    # transparent; each design is one index into that table, veiled or not
    edges = scale.boundaries
    inside = np.concatenate([[edges[0] - 1.0], 0.5 * (edges[:-1] + edges[1:]), [edges[-1]]])
    fills = np.round(np.array([to_rgba(FILL[c]) for c in NO_VALUE]) * 255).astype(np.uint8)
    table = np.concatenate([cmap(scale(inside), bytes=True), fills, np.zeros((1, 4), np.uint8)])
    alpha = FADE[3]
    veiled = table.copy()
    faded = table[:, :3].astype(np.float32) * (1 - alpha) + 255 * np.asarray(FADE[:3], np.float32) * alpha
    veiled[:, :3] = np.round(faded).astype(np.uint8)
    colours = np.concatenate([table, veiled]).view(np.uint32).ravel()  # a cell's 4 bytes as one word
    dv = np.asarray(dv, dtype=float)
    value = is_(cat, VALUE)
    index = np.searchsorted(edges, dv, side="right")  # NaN sorts last: replaced below
    index[~(value & np.isfinite(dv))] = len(table) - 1
    for k, c in enumerate(NO_VALUE):
        index[is_(cat, c)] = len(inside) + k
    index[value & ~np.asarray(sig, dtype=bool)] += len(table)
    image = np.zeros(shape[0] * shape[1], dtype=np.uint32)
    image[cells] = colours[index]
    return image.view(np.uint8).reshape(*shape, 4)


def fades(n_cells: int) -> bool:
    """Whether a grid of n_cells marks its not-significant cells by fading, not hatching."""
    return n_cells > MAX_HATCHED_CELLS


def grid_panel(
    ax, x, y, xs, ys, dv, cat, sig, scale: BoundaryNorm, logx: bool, logy: bool, index=None, cmap=CMAP
) -> None:
    """One cell per grid point (x[i], y[i]) of the grid xs × ys (sorted distinct display
    values): coloured by dv[i] where cat[i] is VALUE (on ``scale`` and ``cmap``: ΔV's
    by default), filled by its category otherwise, hatched (faded, on a large grid:
    ``fades``) where not significant. A grid point without a design stays white.
    ``index``: each design's cell (ix, iy) in xs, ys, where the caller has them (a
    figure's panels share them)."""
    ix, iy = index if index is not None else (np.searchsorted(xs, x), np.searchsorted(ys, y))
    shape = (len(ys), len(xs))
    value = is_(cat, VALUE)
    xe, ye = cell_edges(xs, logx), cell_edges(ys, logy)
    ax.set_facecolor("white")
    hatched = value & ~sig
    if _as_image(xe, ye, logx or logy, large=fades(len(xs) * len(ys))):
        image = cell_colours(shape, iy * len(xs) + ix, dv, cat, sig, scale, cmap)
        extent = (xe[0], xe[-1], ye[0], ye[-1])
        ax.imshow(image, extent=extent, origin="lower", aspect="auto", interpolation="nearest")
    else:
        z = np.full(shape, np.nan)
        z[iy, ix] = np.where(value, dv, np.nan)
        code = np.full(shape, -1)
        for k, c in enumerate(NO_VALUE):
            where = is_(cat, c)
            code[iy[where], ix[where]] = k
        ax.pcolormesh(xe, ye, np.ma.masked_invalid(z), cmap=cmap, norm=scale)
        if (code >= 0).any():
            fills = ListedColormap([FILL[c] for c in NO_VALUE])
            ax.pcolormesh(xe, ye, np.ma.masked_less(code, 0), cmap=fills, vmin=-0.5, vmax=len(NO_VALUE) - 0.5)
        if hatched.any() and fades(len(xs) * len(ys)):
            veil = np.zeros(shape)
            veil[iy[hatched], ix[hatched]] = 1.0
            ax.pcolormesh(xe, ye, np.ma.masked_equal(veil, 0.0), cmap=ListedColormap([FADE]), vmin=0.5, vmax=1.5)
    if hatched.any() and not fades(len(xs) * len(ys)):
        cells = [
            Rectangle((xe[i], ye[j]), xe[i + 1] - xe[i], ye[j + 1] - ye[j])
            for i, j in zip(ix[hatched], iy[hatched], strict=True)
        ]
        patches = PatchCollection(cells, facecolor="none", edgecolor="none", hatch=HATCH, zorder=2)
        patches.set_hatchcolor(MARK)
        patches.set_hatch_linewidth(0.5)
        ax.add_collection(patches)
    if len(x) <= MAX_MARKED_POINTS:
        _markers(ax, np.asarray(x), np.asarray(y), cat, True)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])


def scatter_panel(ax, x, y, dv, cat, sig, scale: BoundaryNorm, logx: bool, logy: bool, cmap=CMAP) -> None:
    """One point per sampled design, in its ΔV colour (or ``cmap``'s on ``scale``),
    hatched where not significant; its category's marker where it has no value."""
    ok = is_(cat, VALUE)
    for where, hatch in ((ok & sig, None), (ok & ~sig, HATCH * 2)):
        points = ax.scatter(
            x[where],
            y[where],
            c=dv[where],
            cmap=cmap,
            norm=scale,
            s=POINT,
            edgecolors=MARK,
            linewidths=0.5,
            hatch=hatch,
        )
        if hatch:
            points.set_hatchcolor(MARK)
            points.set_hatch_linewidth(0.5)
    _markers(ax, np.asarray(x), np.asarray(y), cat, False)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.margins(0.05)


def line_panel(ax, t, dv, se, cat, sig, joined: bool) -> None:
    """ΔV ± 2 se against ``t`` (sorted): filled markers significant, open not; the line
    (``joined``, for grid values) breaks where a design has no value, whose marker sits
    at the panel's foot, never at a number."""
    value = is_(cat, VALUE)
    ax.axhline(0.0, color="0.5", lw=0.8)
    if joined:
        ax.plot(t, np.where(value, dv, np.nan), "-", color="tab:blue", lw=1.0)
    ax.errorbar(t[value], dv[value], yerr=2.0 * se[value], fmt="none", ecolor="tab:blue", elinewidth=0.9, capsize=3)
    ax.plot(t[value & sig], dv[value & sig], "o", color="tab:blue", ms=5)
    ax.plot(t[value & ~sig], dv[value & ~sig], "o", color="tab:blue", mfc="white", ms=5)
    foot = ax.get_xaxis_transform()  # x in data, y in axes fraction
    for c in NO_VALUE:
        where = is_(cat, c)
        if where.any():
            ax.plot(
                t[where], np.full(where.sum(), 0.04), MARKER[c], color=MARK, mfc="none", transform=foot, clip_on=False
            )
    ax.grid(alpha=0.3)


def capture_line_panel(ax, t, p, cat, joined: bool) -> None:
    """The capture probability ``p`` [0-1] against ``t`` (sorted): markers (joined by a
    line for grid values, broken where a design has none), no error bars (a share of
    starts, not a mean); a failed design's marker at the panel's foot."""
    value = is_(cat, VALUE)
    if joined:
        ax.plot(t, np.where(value, p, np.nan), "-", color="tab:green", lw=1.0)
    ax.plot(t[value], p[value], "o", color="tab:green", ms=5)
    foot = ax.get_xaxis_transform()
    for c in NO_VALUE:
        where = is_(cat, c)
        if where.any():
            ax.plot(
                t[where], np.full(where.sum(), 0.04), MARKER[c], color=MARK, mfc="none", transform=foot, clip_on=False
            )
    ax.set_ylim(-0.05, 1.05)
    ax.grid(alpha=0.3)


def legend_handles(kind: str, present: set[str], n_cells: int = 0) -> list[tuple]:
    """(handle, text) pairs explaining the marks of a ``kind`` ("grid", "scatter",
    "line") figure of ``n_cells`` grid cells, for the categories ``present`` in it."""
    items = []
    marked = kind != "grid" or n_cells <= MAX_MARKED_POINTS
    if kind == "grid":
        if marked:
            items.append((Line2D([], [], ls="none", marker=".", color=MARK), "grid point: one design"))
        if fades(n_cells):
            faded = Patch(facecolor=CMAP(0.85), edgecolor=MARK, lw=0.5, alpha=1 - FADE[3])
            items.append((faded, NOT_SIGNIFICANT_FADED))
        else:
            items.append((Patch(facecolor="white", edgecolor=MARK, hatch=HATCH, lw=0.5), NOT_SIGNIFICANT))
    elif kind == "scatter":
        items.append((Line2D([], [], ls="none", marker="o", color="tab:blue", mec=MARK), "one design"))
        items.append((Patch(facecolor="white", edgecolor=MARK, hatch=HATCH, lw=0.5), NOT_SIGNIFICANT))
    else:
        items.append((Line2D([], [], marker="o", color="tab:blue"), "ΔV ± 2 se, significant"))
        items.append((Line2D([], [], ls="none", marker="o", color="tab:blue", mfc="white"), NOT_SIGNIFICANT))
    for c in NO_VALUE:
        if c in present:
            mark = Line2D([], [], ls="none", marker=MARKER[c], color=MARK, mfc="none", ms=6)
            fill = Patch(facecolor=FILL[c], edgecolor="none")
            handle = (fill, mark) if kind == "grid" and marked else fill if kind == "grid" else mark
            items.append((handle, MEANING[c]))
    return items
