"""Figures of the reproduction report's open questions (matplotlib, no Warp).

Improvements in % (positive = better), error bars of two standard errors; maps drawn
one cell per design as the sweep maps are (plots.map_panels).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.cm import ScalarMappable
from matplotlib.figure import Figure

from pistonnes.io.atomic import save_figure
from pistonnes.model.display import decimals, label, number, shown
from pistonnes.plots.map_panels import CMAP, category, grid_panel, grid_ticks, legend_handles, levels, log_axis, norm

METRIC = "severity_top"


def _map_panel(ax, df: pd.DataFrame, title: str, scale, hatch_not_significant: bool) -> None:
    """ΔV severity_top over k_t × c_t, one cell per design (plots.map_panels)."""
    x, y = shown("k_t", df["k_t"]), shown("c_t", df["c_t"])
    dv = df["dV_" + METRIC].to_numpy(dtype=float)
    if hatch_not_significant:
        sig = df["dV_" + METRIC + "_significant"].astype("boolean").to_numpy(dtype=bool, na_value=False)
    else:
        sig = np.ones(len(df), dtype=bool)
    cat = category_of(df)
    xs, ys = np.unique(x), np.unique(y)
    grid_panel(ax, x, y, xs, ys, dv, cat, sig, scale, log_axis(xs), log_axis(ys))
    grid_ticks(ax.xaxis, xs, [number(v, decimals(xs)) for v in xs])
    grid_ticks(ax.yaxis, ys, [number(v, decimals(ys)) for v in ys])
    ax.set_title(title, fontsize=10)
    ax.set_xlabel(label("k_t"))
    ax.set_ylabel(label("c_t"))


def noise_figure(one: pd.DataFrame, many: pd.DataFrame, cycles: int, path: Path) -> Path:
    """The one-cycle map beside the many-cycle map, on one colour scale."""
    values = np.concatenate([one["dV_" + METRIC].to_numpy(float), many["dV_" + METRIC].to_numpy(float)])
    edges = levels(values)
    scale = norm(edges)
    fig = Figure(figsize=(12, 5.6), dpi=130, layout="constrained")
    a, b = fig.subplots(1, 2)
    _map_panel(a, one, "one evaluation cycle (as in the seed)", scale, False)
    _map_panel(b, many, f"mean of {cycles} evaluation cycles (hatched: |ΔV| < 2 se)", scale, True)
    bar = fig.colorbar(ScalarMappable(norm=scale, cmap=CMAP), ax=[a, b], ticks=edges, shrink=0.9)
    bar.set_label("ΔV severity at the skirt top [%]  (+ better)")
    handles = legend_handles("grid", set(category_of(one)) | set(category_of(many)))
    fig.legend(
        [h for h, _ in handles], [t for _, t in handles], loc="outside lower center", ncol=2, fontsize=8, frameon=False
    )
    fig.suptitle("Severity improvement at the skirt top, 3500 rpm: one cycle against many (one cell per design)")
    return save_figure(fig, path)


def category_of(df: pd.DataFrame) -> np.ndarray:
    status = df["status"].astype(object).to_numpy() if "status" in df else np.full(len(df), None, dtype=object)
    base = df["base_status"].astype(object).to_numpy() if "base_status" in df else np.full(len(df), None, dtype=object)
    return category(status, base, np.isfinite(df["dV_" + METRIC].to_numpy(dtype=float)))


def _curves(ax, curves: dict[str, pd.DataFrame], x: str = "speed_rpm") -> None:
    for i, (name, df) in enumerate(curves.items()):
        df = df.sort_values(x)
        ax.errorbar(
            df[x],
            df["dV_" + METRIC],
            yerr=2 * df["dV_" + METRIC + "_se"],
            marker="o",
            ms=4,
            capsize=3,
            label=name,
            color=f"C{i}",
        )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel(label("speed_rpm"))
    ax.set_ylabel(f"{label('dV_' + METRIC)}  (+ better)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def cubic_linear_figure(pairs: pd.DataFrame, path: Path) -> Path:
    fig = Figure(figsize=(9, 5), dpi=130, layout="constrained")
    ax = fig.subplots()
    for i, (k_t, g) in enumerate(pairs.groupby("k_t")):
        g = g.sort_values("speed_rpm")
        ax.errorbar(
            g["speed_rpm"] - 15,
            g["dV_" + METRIC + "_cubic"],
            yerr=2 * g["dV_" + METRIC + "_se_cubic"],
            marker="o",
            ms=4,
            capsize=3,
            color=f"C{i}",
            label=f"cubic k_t = {k_t:g}",
        )
        ax.errorbar(
            g["speed_rpm"] + 15,
            g["dV_" + METRIC + "_linear"],
            yerr=2 * g["dV_" + METRIC + "_se_linear"],
            marker="s",
            ms=4,
            capsize=3,
            color=f"C{i}",
            ls="--",
            mfc="none",
            label=f"linear k_l = {g['k_l'].iloc[0]:.3g} N m/rad",
        )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel(label("speed_rpm"))
    ax.set_ylabel(f"{label('dV_' + METRIC)}  (+ better)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.suptitle("Cubic springs against linear springs of the same moment at the peak relative angle (c_t = 0.01)")
    return save_figure(fig, path)


def remedies_figure(curves: dict[str, pd.DataFrame], path: Path) -> Path:
    fig = Figure(figsize=(9, 5), dpi=130, layout="constrained")
    _curves(fig.subplots(), curves)
    fig.suptitle("Conventional remedies (2-DOF, against the default piston) and the absorber, across speed")
    return save_figure(fig, path)


def robust_figure(robust: pd.DataFrame, best: pd.DataFrame, name: str, path: Path) -> Path:
    fig = Figure(figsize=(9, 5), dpi=130, layout="constrained")
    ax = fig.subplots()
    _curves(ax, {name: robust, "best design at each speed": best})
    for _, row in best.iterrows():
        ax.annotate(
            f"{row['k_t']:g}, {row['c_t']:g}",
            (row["speed_rpm"], row["dV_" + METRIC]),
            textcoords="offset points",
            xytext=(4, 6),
            fontsize=7,
        )
    fig.suptitle("The design whose worst speed is best, against the best design at each speed (labels: k_t, c_t)")
    return save_figure(fig, path)
