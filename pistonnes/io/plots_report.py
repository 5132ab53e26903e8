"""Figures of the reproduction report's open questions (matplotlib, no Warp).

Improvements in % (positive = better), error bars of two standard errors.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.colors import BoundaryNorm
from matplotlib.figure import Figure

from .atomic import save_figure

METRIC = "severity_top"


def _map_panel(fig, ax, df: pd.DataFrame, title: str, levels, hatch_not_significant: bool) -> None:
    grid = df.pivot_table(index="c_t", columns="k_t", values="dV_" + METRIC)
    x, y = grid.columns.to_numpy(), grid.index.to_numpy()
    z = np.ma.masked_invalid(grid.to_numpy(float))
    norm = BoundaryNorm(levels, 256)
    cs = ax.contourf(x, y, z, levels=levels, cmap="RdBu", norm=norm, extend="both")
    if hatch_not_significant:
        sig = df.assign(s=df["dV_" + METRIC + "_significant"].astype("boolean")).pivot_table(
            index="c_t", columns="k_t", values="s", aggfunc="first"
        )
        known = sig.notna().to_numpy()
        not_sig = np.where(known, ~sig.to_numpy(dtype=bool, na_value=False), True).astype(float)
        ax.contourf(
            x,
            y,
            np.ma.masked_invalid(np.where(np.isfinite(z.filled(np.nan)), not_sig, np.nan)),
            levels=[0.5, 1.5],
            colors="none",
            hatches=["///"],
        )
    ax.set_title(title)
    ax.set_xlabel("k_t [N m/rad³]")
    ax.set_ylabel("c_t [N m s/rad]")
    fig.colorbar(cs, ax=ax, label="ΔV severity_top [%]  (+ better)")


def noise_figure(one: pd.DataFrame, many: pd.DataFrame, cycles: int, path: Path) -> Path:
    values = np.concatenate([one["dV_" + METRIC].dropna(), many["dV_" + METRIC].dropna()])
    vmax = max(float(np.max(np.abs(values))), 1.0) if values.size else 1.0
    vmax = 5.0 * np.ceil(vmax / 5.0)  # levels at round per cents
    levels = np.linspace(-vmax, vmax, int(2 * vmax / 2.5) + 1) if vmax <= 40 else np.linspace(-vmax, vmax, 17)
    fig = Figure(figsize=(12, 5), dpi=130, layout="constrained")
    a, b = fig.subplots(1, 2)
    _map_panel(fig, a, one, "one evaluation cycle (as in the seed)", levels, False)
    _map_panel(fig, b, many, f"mean of {cycles} evaluation cycles (hatched: |ΔV| < 2 se)", levels, True)
    fig.suptitle("Severity improvement at the skirt top, 3500 rpm: one cycle against many")
    return save_figure(fig, path)


def _curves(ax, curves: dict[str, pd.DataFrame], x: str = "speed_rpm") -> None:
    for i, (label, df) in enumerate(curves.items()):
        df = df.sort_values(x)
        ax.errorbar(
            df[x],
            df["dV_" + METRIC],
            yerr=2 * df["dV_" + METRIC + "_se"],
            marker="o",
            ms=4,
            capsize=3,
            label=label,
            color=f"C{i}",
        )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("ΔV severity_top [%]  (+ better)")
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
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("ΔV severity_top [%]  (+ better)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.suptitle("Cubic springs against linear springs of the same moment at the peak relative angle (c_t = 0.01)")
    return save_figure(fig, path)


def remedies_figure(curves: dict[str, pd.DataFrame], path: Path) -> Path:
    fig = Figure(figsize=(9, 5), dpi=130, layout="constrained")
    _curves(fig.subplots(), curves)
    fig.suptitle("Conventional remedies (2-DOF, against the default piston) and the absorber, across speed")
    return save_figure(fig, path)


def robust_figure(robust: pd.DataFrame, best: pd.DataFrame, label: str, path: Path) -> Path:
    fig = Figure(figsize=(9, 5), dpi=130, layout="constrained")
    ax = fig.subplots()
    _curves(ax, {label: robust, "best design at each speed": best})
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
