"""Figures of docs/robust_design.md (matplotlib, no Warp): the robust design's
improvement over the scenarios against the default design's, and what the pistons that
show the seed's claims have in common. Error bars ± 1 standard error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pistonnes.io.atomic import save_figure


def distribution_figure(rows: dict[str, pd.DataFrame], metric: str, path: Path) -> Path:
    """Per design (name -> its rows at every scenario), the scenarios' improvements
    sorted from worst to best, each ± 1 se: an empirical distribution with error bars."""
    fig = Figure(figsize=(7, 4.2), dpi=130, layout="constrained")
    ax = fig.subplots()
    for k, (name, df) in enumerate(rows.items()):
        d = df.sort_values(metric)
        v = d[metric].to_numpy(float)
        se = d[metric + "_se"].to_numpy(float)
        q = (np.arange(len(v)) + 0.5) / len(v)
        ax.errorbar(q, v, yerr=se, fmt="o-" if k == 0 else "s--", ms=3, capsize=2, lw=0.8, label=name)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("share of scenarios (speeds × sampled pistons), worst to best")
    ax.set_ylabel("ΔV severity at the skirt top [%]  (+ better)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Improvement at each scenario, re-evaluated on fresh cycles (± 1 se); no value: not ok", fontsize=8)
    return save_figure(fig, path)


def claims_figure(table: pd.DataFrame, params: dict, path: Path) -> Path:
    """Per claim, each parameter's mean position in its Table 1 range (0 = start, 1 =
    stop) among the pistons where the claim holds (agrees or partly) and where it does
    not, ± 1 se."""
    claims = list(dict.fromkeys(table["claim"]))
    fig = Figure(figsize=(8, 2.8 * len(claims)), dpi=130, layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(claims), 1))
    names = list(params)
    x = np.arange(len(names))
    for ax, claim in zip(axes, claims, strict=True):
        t = table[table["claim"] == claim].set_index("parameter").loc[names]
        for off, which, label in ((-0.2, "holds", "claim holds"), (0.2, "fails", "does not hold")):
            n = int(t[f"n_{which}"].iloc[0])
            ax.errorbar(x + off, t[f"mean_{which}"], yerr=t[f"se_{which}"], fmt="o", capsize=3, label=f"{label} ({n})")
        ax.axhline(0.5, color="0.6", lw=0.6)
        ax.set_xticks(x, names, fontsize=8)
        ax.set_ylim(-0.1, 1.1)
        ax.set_ylabel("position in range")
        ax.set_title(claim, fontsize=8)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    return save_figure(fig, path)
