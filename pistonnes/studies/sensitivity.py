"""Global sensitivity: first-order and total Sobol indices of a ``mode = "sobol"`` sweep
(``pistonnes analyze sobol DIR --metric NAME``), by SALib's estimators with bootstrap
confidence intervals. Host-side pandas, no Warp.

The sweep's sampled axes are the inputs; each grid point (the values of its grid axes)
is analysed on its own. Rows are Saltelli blocks: base sample j is the rows j (k + 2) to
(j + 1)(k + 2) - 1 (A, the k mixed rows, B). A design with no value (not ok, or a null
metric) would break its block, so blocks with any missing value are dropped whole and
their count is reported: the indices are then those of the designs that ran, a bias where
failures cluster in one corner of the box.

The metric is a cycle mean with its own noise (``<metric>_se``): noise adds to the
variance of the output and to the total indices (each by about the noise share of the
variance, ``noise_share`` = mean(se²)/Var), not to the first-order ones in expectation;
it is reported beside the indices.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pistonnes.errors import OutputError, QueryError


@dataclass
class SobolResult:
    folder: Path
    metric: str
    table: pd.DataFrame  # per grid point and input: S1, S1_conf, ST, ST_conf (95 %)
    blocks: dict  # grid point -> (blocks used, blocks in all)
    noise_share: dict  # grid point -> mean(se^2) / Var(metric)
    files: list


def sobol_indices(y: np.ndarray, names: list[str], resamples: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Indices of outputs ``y`` in Saltelli order for inputs ``names`` (SALib)."""
    from SALib.analyze import sobol

    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    si = sobol.analyze(
        problem, np.asarray(y, float), calc_second_order=False, num_resamples=resamples, conf_level=0.95, seed=seed
    )
    return pd.DataFrame(
        {"input": names, "S1": si["S1"], "S1_conf": si["S1_conf"], "ST": si["ST"], "ST_conf": si["ST_conf"]}
    )


def sobol_from_folder(folder: Path, metric: str, resamples: int = 1000, seed: int = 0) -> SobolResult:
    """Indices of ``metric`` over a mode = 'sobol' sweep in ``folder``; writes
    ``sobol-<metric>.parquet`` and ``plots/sobol-<metric>.png`` there. An unfinished
    sweep is refused (SweepUnfinished): its Saltelli blocks would be dropped as if
    they had failed."""
    from pistonnes.io.dataset import finished_designs, read_sweep
    from pistonnes.io.parquet import write_frame
    from pistonnes.plots.sensitivity import sobol_figure

    folder = Path(folder)
    finished_designs(folder)
    df = read_sweep(folder)
    meta = df.attrs["metadata"]
    if meta.get("mode") != "sobol":
        raise OutputError(
            f"{str(folder)!r} holds a mode = {meta.get('mode')!r} sweep; expected one with [sweep] mode = 'sobol'",
            str(folder),
        )
    if metric not in df.columns:
        numeric = [c for c in df.columns if pd.api.types.is_float_dtype(df[c])]
        raise QueryError(f"--metric {metric!r}: not a column of this sweep; expected one of {', '.join(numeric[:40])}")
    sampled = [a["column"] for a in meta["axes"] if a["sampled"]]
    grid = [a["column"] for a in meta["axes"] if not a["sampled"]]
    k = len(sampled)
    block = k + 2
    ok = df["status"].astype(str) == "ok"
    if metric.startswith("base_") and "base_status" in df:
        ok = df["base_status"].astype(str) == "ok"
    rows, blocks, noise = [], {}, {}
    groups = df.groupby(grid, sort=True) if grid else [((), df)]
    for key, g in groups:
        g = g.sort_values("design_id")
        y = g[metric].to_numpy(float)
        good = (ok.loc[g.index].to_numpy() & np.isfinite(y)).reshape(-1, block).all(axis=1)
        n_all = len(good)
        if good.sum() < 2:
            raise QueryError(
                f"--metric {metric!r}: {int(good.sum())} of {n_all} Sobol blocks have a value at every point; expected at least 2"
            )
        y_used = y.reshape(-1, block)[good].ravel()
        t = sobol_indices(y_used, sampled, resamples, seed)
        point = dict(zip(grid, key if isinstance(key, tuple) else (key,), strict=True))
        for c, v in point.items():
            t.insert(0, c, v)
        var = float(np.var(y_used, ddof=1))
        se_col = metric + "_se"
        se_used = g[se_col].to_numpy(float).reshape(-1, block)[good].ravel() if se_col in g else np.array([])
        share = (
            float(np.mean(se_used**2) / var)
            if len(se_used) and np.isfinite(se_used).all() and var > 0
            else float("nan")
        )
        t["blocks_used"], t["blocks"], t["noise_share"] = int(good.sum()), n_all, share
        rows.append(t)
        label = ", ".join(f"{c} = {v:g}" for c, v in point.items()) or "the sweep"
        blocks[label], noise[label] = (int(good.sum()), n_all), share
    table = pd.concat(rows, ignore_index=True)
    meta_out = {"config": df.attrs["config"], "metric": metric, "resamples": resamples, "seed": seed, **meta}
    write_frame(
        table, folder / f"sobol-{metric}.parquet", meta_out, {"S1": "1", "S1_conf": "1", "ST": "1", "ST_conf": "1"}
    )
    fig = sobol_figure(table, metric, grid, folder / "plots" / f"sobol-{metric}.png")
    return SobolResult(folder, metric, table, blocks, noise, [fig])


def sobol_text(r: SobolResult) -> str:
    lines = [f"pistonnes analyze sobol: {r.metric}, first-order S1 and total ST indices ± 95 % bootstrap half-width"]
    grid = [
        c
        for c in r.table.columns
        if c not in ("input", "S1", "S1_conf", "ST", "ST_conf", "blocks_used", "blocks", "noise_share")
    ]
    groups = r.table.groupby(grid, sort=True) if grid else [((), r.table)]
    for (label, (used, total)), (_, t) in zip(r.blocks.items(), groups, strict=True):
        share = r.noise_share[label]
        noise = f"; cycle noise is {100 * share:.0f} % of the variance" if np.isfinite(share) else ""
        lines.append(f"  at {label}: {used} of {total} base samples complete{noise}")
        for _, row in t.sort_values("ST", ascending=False).iterrows():
            lines.append(
                f"    {row['input']:>10s}: S1 = {row['S1']:+.3f} ± {row['S1_conf']:.3f}, ST = {row['ST']:+.3f} ± {row['ST_conf']:.3f}"
            )
    lines.append(f"  files: {r.folder}/sobol-{r.metric}.parquet, {r.folder}/plots/sobol-{r.metric}.png")
    return "\n".join(lines)
