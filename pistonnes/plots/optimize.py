"""Figures of ``pistonnes optimize`` (matplotlib, no Warp): convergence of each
objective over the generations, and for several objectives the Pareto set. Error bars
are ± 1 standard error; noisy values (as the search saw them) are told apart from the
re-evaluated ones."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pistonnes.io.atomic import save_figure


def _unit(o) -> str:
    return {"%": "[%]", "1": "", "": ""}.get(o.unit, f"[{o.unit}]")


def convergence_figure(result, path: Path) -> Path:
    spec, designs = result.spec, result.designs
    objs = spec.objectives
    fig = Figure(figsize=(6.5, 3.2 * len(objs)), dpi=130, layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(objs), 1))
    for ax, o in zip(axes, objs, strict=True):
        sign = 1 if o.sense == "max" else -1
        gens = np.arange(spec.generations)
        best, median, share = [], [], []
        for g in gens:
            d = designs[(designs["generation"] == g) & designs["feasible"]]
            v = d[o.name].to_numpy(float)
            best.append(sign * np.max(sign * v) if len(v) else np.nan)
            median.append(np.median(v) if len(v) else np.nan)
            share.append(len(d) / max(1, (designs["generation"] == g).sum()))
        ax.plot(gens + 1, best, "o-", label="best of the generation (noisy: biased upward)")
        ax.plot(gens + 1, median, "s--", color="0.5", label="median of the feasible designs")
        if result.best:
            b = result.best
            ax.errorbar(
                [spec.generations + 0.6],
                [b["value"]],
                yerr=[b["se"]],
                fmt="D",
                color="C3",
                capsize=4,
                label="final pick, re-evaluated on fresh cycles (± 1 se)",
            )
        ax.set_xlabel("generation")
        ax.set_ylabel(f"{o.name} {_unit(o)}")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        low = [g + 1 for g, s in zip(gens, share, strict=True) if s < 1]
        if low:
            ax.set_title(f"some designs infeasible in generations {low[0]}-{low[-1]}", fontsize=8)
    fig.suptitle(f"{spec.method}: {spec.population} designs a generation", fontsize=10)
    return save_figure(fig, path)


def pareto_figure(result, path: Path) -> Path:
    spec, designs, cand = result.spec, result.designs, result.candidates
    a, b = spec.objectives[:2]
    fig = Figure(figsize=(6.5, 5), dpi=130, layout="constrained")
    ax = fig.subplots()
    feas = designs[designs["feasible"]]
    ax.scatter(feas[a.name], feas[b.name], s=8, color="0.7", label="every feasible design (noisy)")
    if len(cand):
        ax.errorbar(
            cand["noisy_" + a.name],
            cand["noisy_" + b.name],
            fmt="o",
            mfc="none",
            color="C0",
            label="noisy Pareto set",
        )
        ax.errorbar(
            cand["r1_" + a.name],
            cand["r1_" + b.name],
            xerr=cand["r1_" + a.name + "_se"],
            yerr=cand["r1_" + b.name + "_se"],
            fmt="D",
            color="C3",
            capsize=3,
            label="re-evaluated on fresh cycles (± 1 se)",
        )
    ax.set_xlabel(f"{a.name} {_unit(a)}")
    ax.set_ylabel(f"{b.name} {_unit(b)}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(
        "Pareto set: " + ", ".join(f"{o.name} ({'higher' if o.sense == 'max' else 'lower'} is better)" for o in (a, b)),
        fontsize=8,
    )
    return save_figure(fig, path)


def draw_optimize_figures(result, folder: Path) -> list[Path]:
    folder = Path(folder)
    paths = [convergence_figure(result, folder / "convergence.png")]
    if len(result.spec.objectives) > 1:
        paths.append(pareto_figure(result, folder / "pareto.png"))
    return paths
