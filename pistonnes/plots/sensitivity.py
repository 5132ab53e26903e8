"""The bar chart of ``pistonnes analyze sobol`` (matplotlib, no Warp): first-order and
total Sobol indices per input, with their 95 % bootstrap confidence intervals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pistonnes.io.atomic import save_figure
from pistonnes.model.display import label


def sobol_figure(table: pd.DataFrame, metric: str, grid: list[str], path: Path, title: str | None = None) -> Path:
    groups = list(table.groupby(grid, sort=True)) if grid else [((), table)]
    fig = Figure(figsize=(7.5, 3.0 * len(groups) + 0.6), dpi=130, layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(groups), 1))
    for ax, (key, t) in zip(axes, groups, strict=True):
        x = np.arange(len(t))
        ax.bar(x - 0.2, t["S1"], 0.4, yerr=t["S1_conf"], capsize=3, label="first order S1")
        ax.bar(x + 0.2, t["ST"], 0.4, yerr=t["ST_conf"], capsize=3, label="total ST")
        ax.set_xticks(x, [label(c) if c else c for c in t["input"]], rotation=20, ha="right", fontsize=7)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_ylabel("index")
        share = t["noise_share"].iloc[0] if "noise_share" in t else np.nan
        where = ", ".join(f"{c} = {v:g}" for c, v in zip(grid, key if isinstance(key, tuple) else (key,), strict=False))
        note = f"cycle noise {100 * share:.0f} % of the variance" if np.isfinite(share) else ""
        ax.set_title(" — ".join(s for s in (where, note) if s), fontsize=8)
        ax.legend(fontsize=7)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title or f"Sobol indices of {metric} (error bars: 95 % bootstrap intervals)", fontsize=10)
    return save_figure(fig, path)
