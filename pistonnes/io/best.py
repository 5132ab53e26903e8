"""``pistonnes best``: which designs of a finished sweep to pick, with their errors.

For one criterion M (``dV_M``, the improvement over the 2-DOF baseline [%], + better):

- per operating point (each value of the swept drive and piston axes, e.g. each
  speed; the one configured point when none is swept), the ``n`` best designs among
  those that are ``ok`` and *significantly* better (ΔV > 0 and |ΔV| ≥ 2 se);
- the robust design: among the designs (values of the swept absorber axes) that are
  ``ok`` with a value at every operating point, the one whose worst point is best
  (max over designs of the min over points), with that worst value ± se;
- the default design beside them: the config's own absorber values where the sweep
  ran them, else the nearest swept design (axis by axis, in units of each axis' span),
  which the text says.

Every selection is a maximum over noisy estimates, so the values picked are biased
upward by up to a few standard errors; the text says so. Pure pandas: ``best_designs``
returns tables, ``best_text`` renders them with io.display's names and units.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from ..config import value_in_dict
from ..errors import QueryError
from ..statistics import IMPROVED as CRITERIA
from .dataset import finished_designs, finished_metadata
from .display import decimals, display, number, shown, value_se


@dataclass(frozen=True)
class BestDesigns:
    """The answer for one criterion. Tables hold the operating-point columns
    (``points``), the design columns (``design``), ``dV`` and ``se`` [%]."""

    metric: str
    points: list[str]
    design: list[str]
    best: pd.DataFrame  # per point, ranks 1..n: point columns, rank, design columns, dV, se
    robust: pd.DataFrame  # the robust design at each point (empty where there is none)
    robust_reason: str  # why there is no robust design ("" where there is one)
    n_complete: int  # designs ok with a value at every point
    default: pd.DataFrame  # the default (or nearest) design at each point, with its status
    default_design: dict  # design column -> the config's value
    default_exact: bool  # whether the sweep ran the config's own design
    baseline: pd.DataFrame  # per point: the 2-DOF baseline's value of the metric and its se
    units: dict = field(default_factory=dict)
    sampled: frozenset = frozenset()
    n_points: int = 1


def read_sweep_designs(folder: Path) -> tuple[pd.DataFrame, dict]:
    """The designs table and metadata of the finished sweep in ``folder`` (an unfinished
    one is refused: SweepUnfinished; a folder without a dataset: NotASweep)."""
    designs_dir, _ = finished_designs(folder)
    meta = finished_metadata(folder)
    names = pq.read_schema(sorted(designs_dir.glob("*.parquet"))[0]).names
    wanted = [a["column"] for a in meta["axes"]] + ["status", "base_cycles", "scenario"]
    for m in CRITERIA:
        wanted += [f"dV_{m}", f"dV_{m}_se", f"dV_{m}_significant", f"base_{m}", f"base_{m}_std"]
    return pd.read_parquet(designs_dir, columns=[c for c in wanted if c in names]), meta


def best_from_folder(folder: Path, metric: str = "severity_top", n: int = 3) -> BestDesigns:
    designs, meta = read_sweep_designs(folder)
    return best_designs(designs, meta["axes"], meta["config"], meta.get("units", {}), metric, n)


def _point_axis(axis: dict) -> bool:
    """An axis that changes the operating point (drive or piston), not the design."""
    return axis.get("kind", "drive" if axis["column"] == "speed_rpm" else "absorber") != "absorber"


def best_designs(
    designs: pd.DataFrame, axes: list[dict], config: dict, units: dict, metric: str = "severity_top", n: int = 3
) -> BestDesigns:
    """The best designs per operating point, the robust design and the default design
    for criterion ``metric`` of a sweep's ``designs`` table (see the module doc)."""
    if metric not in CRITERIA:
        raise QueryError(f"metric {metric!r}: expected one of {', '.join(CRITERIA)}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise QueryError(f"n = {n}: expected an integer >= 1 (designs listed per operating point)")
    dv = f"dV_{metric}"
    if dv not in designs:
        raise QueryError(
            f"the dataset holds no {dv}: the sweep ran without the absorber; expected a sweep with [absorber] enabled = true"
        )
    points = [a["column"] for a in axes if _point_axis(a)]
    if "scenario" in designs:  # each scenario sample is an operating point ([sweep.scenarios])
        points.append("scenario")
    design = [a["column"] for a in axes if not _point_axis(a)]
    sampled = frozenset(a["column"] for a in axes if a.get("sampled"))
    rows = designs.assign(
        dV=designs[dv].to_numpy(dtype=float),
        se=designs[f"{dv}_se"].to_numpy(dtype=float),
        significant=designs[f"{dv}_significant"].astype("boolean").to_numpy(dtype=bool, na_value=False),
        status=designs["status"].astype(str) if "status" in designs else "ok",
    )
    valid = rows[(rows["status"] == "ok") & np.isfinite(rows["dV"])]
    keys = points or None
    n_points = int(rows.groupby(points).ngroups) if points else 1
    better = valid[valid["significant"] & (valid["dV"] > 0)]
    best = _top(better, points, design, n)
    robust, reason, n_complete = _robust(valid, points, design, n_points, bool(sampled & set(design)))
    default_design = {a["column"]: _config_value(config, a["name"]) for a in axes if not _point_axis(a)}
    default, exact = _default(rows, points, design, default_design)
    return BestDesigns(
        metric=metric,
        points=points,
        design=design,
        best=best,
        robust=robust,
        robust_reason=reason,
        n_complete=n_complete,
        default=default,
        default_design=default_design,
        default_exact=exact,
        baseline=_baseline(rows, metric, keys),
        units=units,
        sampled=sampled,
        n_points=n_points,
    )


def _config_value(config: dict, name: str) -> float:
    return float(value_in_dict(config, name))


def _ordered(df: pd.DataFrame, design: list[str]) -> pd.DataFrame:
    """Best first; ties in the order of the design values, so the answer is unique."""
    return df.sort_values(["dV", *design], ascending=[False] + [True] * len(design), kind="stable")


def _top(better: pd.DataFrame, points: list[str], design: list[str], n: int) -> pd.DataFrame:
    columns = [*points, "rank", *design, "dV", "se"]
    if better.empty:
        return pd.DataFrame(columns=columns)
    ordered = _ordered(better, design)
    top = ordered.groupby(points, sort=True).head(n) if points else ordered.head(n)
    top = top.sort_values([*points, "dV"], ascending=[True] * len(points) + [False], kind="stable")
    ranks = top.groupby(points, sort=False).cumcount() + 1 if points else np.arange(1, len(top) + 1)
    return top.assign(rank=ranks)[columns].reset_index(drop=True)


def _robust(valid: pd.DataFrame, points: list[str], design: list[str], n_points: int, sampled: bool):
    """(the robust design at each point, why there is none, designs ok at every point)."""
    columns = [*points, *design, "dV", "se", "significant"]
    if not design:  # no absorber axis: the only design is the config's, ok everywhere or not
        complete = valid if len(valid) == n_points else valid.iloc[0:0]
        reason = "" if len(complete) else "the design is not ok at every operating point"
        return complete[columns].reset_index(drop=True), reason, 1 if len(complete) else 0
    counts = valid.groupby(design, sort=True)["dV"].transform("size")
    complete = valid[counts == n_points]
    if complete.empty:
        why = "no design was run and ok at every operating point"
        if sampled:
            why += " (sampled designs differ from one grid point to the next)"
        return pd.DataFrame(columns=columns), why, 0
    per = complete.groupby(design, sort=True)["dV"].agg(["min", "mean"]).reset_index()
    pick = per.sort_values(["min", "mean", *design], ascending=[False, False] + [True] * len(design)).iloc[0]
    chosen = np.logical_and.reduce([complete[c] == pick[c] for c in design])
    robust = complete[chosen].sort_values(points) if points else complete[chosen]
    return robust[columns].reset_index(drop=True), "", len(per)


def _default(rows: pd.DataFrame, points: list[str], design: list[str], want: dict):
    """The default design's row at each point (nearest swept design where it was not
    run) and whether every one is the config's own."""
    columns = [*points, *design, "dV", "se", "significant", "status"]
    if not design:
        return rows[columns].reset_index(drop=True), True
    span = {c: float(np.ptp(rows[c].to_numpy(dtype=float))) or 1.0 for c in design}
    distance = sum(((rows[c].to_numpy(dtype=float) - want[c]) / span[c]) ** 2 for c in design)
    scored = rows.assign(_distance=distance)
    groups = scored.groupby(points, sort=True) if points else [((), scored)]
    picked = [g.iloc[[int(np.argmin(g["_distance"].to_numpy()))]] for _, g in groups]
    default = pd.concat(picked)
    exact = bool(np.all(np.isclose(default["_distance"].to_numpy(), 0.0, atol=1e-24)))
    return default[columns].reset_index(drop=True), exact


def _baseline(rows: pd.DataFrame, metric: str, keys) -> pd.DataFrame:
    """The 2-DOF baseline's value of ``metric`` and its se at each point (NaN if absent)."""
    base = rows[f"base_{metric}"] if f"base_{metric}" in rows else pd.Series(np.nan, index=rows.index)
    if f"base_{metric}_std" in rows and "base_cycles" in rows:
        se = rows[f"base_{metric}_std"] / np.sqrt(rows["base_cycles"].astype(float))
    else:
        se = pd.Series(np.nan, index=rows.index)
    frame = rows[keys or []].assign(value=base.to_numpy(dtype=float), se=se.to_numpy(dtype=float))
    return frame.groupby(keys, sort=True).first().reset_index() if keys else frame.iloc[:1].reset_index(drop=True)


# --- text -----------------------------------------------------------------------------


def _pm(dv: float, se: float) -> str:
    if not np.isfinite(dv):
        return "no value"
    return f"{dv:+.1f} ± {se:.1f} %" if np.isfinite(se) else f"{dv:+.1f} % (no se)"


def _values(b: BestDesigns, row, columns: list[str]) -> str:
    """``k_t = 67 N m/rad³, c_t = 0.01 N m s/rad``: rounded as the axis' swept values."""
    parts = []
    for c in columns:
        d = display(c, b.units)
        v = float(row[c]) * d.scale
        digits = decimals([v], 3) if c in b.sampled else _digits(b, c)
        parts.append(f"{d.symbol or d.name} = {number(v, digits)} {d.unit}".rstrip())
    return ", ".join(parts)


def _digits(b: BestDesigns, column: str) -> int:
    values = pd.concat([t[column] for t in (b.best, b.robust, b.default) if column in t and len(t)])
    return decimals(shown(column, values.unique(), b.units))


def _point(b: BestDesigns, row) -> str:
    return _values(b, row, b.points) if b.points else "the configured operating point"


def _significance(row) -> str:
    return "" if bool(row["significant"]) else " (not significant)"


def best_text(b: BestDesigns, folder: str | Path | None = None, short: bool = False) -> str:
    """The answer as text: per point the best designs and the default's value, then the
    robust design against the default; ``short``: the two summary lines and where the
    rest is (``pistonnes best FOLDER``)."""
    d = display(b.metric)
    head = f"best designs for {d.name}: ΔV [%] ± 1 se, + = better than the 2-DOF piston"
    lines = [f"  {head}:"] if short else [f"pistonnes best: {head}; significant: |ΔV| ≥ 2 se"]
    indent = "    " if short else "  "
    if not short:
        for _, point in _point_rows(b):
            lines.append(f"  at {_point(b, point)}{_baseline_text(b, point)}:")
            ranked = _matching(b.best, b.points, point)
            if ranked.empty:
                lines.append("    no design is significantly better here")
            for _, r in ranked.iterrows():
                lines.append(f"    {int(r['rank'])}. {_values(b, r, b.design)}: {_pm(r['dV'], r['se'])}")
            for _, r in _matching(b.default, b.points, point).iterrows():
                lines.append(f"    {_default_name(b, r)}: {_default_value(r)}")
    lines.append(indent + _robust_line(b))
    lines.append(indent + _default_worst_line(b))
    if short:
        where = f"pistonnes best {folder}" if folder else "pistonnes best"
        lines.append(f"{indent}the best designs at each operating point: {where}")
    else:
        lines.append(
            "  Each pick is a maximum over noisy estimates: its ΔV is biased upward by up to a few standard errors."
        )
    return "\n".join(lines)


def _point_rows(b: BestDesigns):
    return b.baseline.iterrows()


def _matching(table: pd.DataFrame, points: list[str], point) -> pd.DataFrame:
    if not points or table.empty:
        return table
    return table[np.logical_and.reduce([table[c] == point[c] for c in points])]


def _baseline_text(b: BestDesigns, point) -> str:
    d = display(b.metric)
    value, se = float(point["value"]) * d.scale, float(point["se"]) * d.scale
    if not np.isfinite(value):
        return ""
    return f" (2-DOF baseline {d.symbol or d.name} = {value_se(value, se)} {d.unit})".replace("  ", " ")


def _default_name(b: BestDesigns, row) -> str:
    if not b.design:
        return "the configured design"
    values = _values(b, row, b.design)
    return f"default design ({values})" if b.default_exact else f"nearest to the default ({values})"


def _default_value(row) -> str:
    if row["status"] != "ok":
        return f"no value ({str(row['status']).replace('_', ' ')})"
    return _pm(row["dV"], row["se"]) + _significance(row)


def _worst(table: pd.DataFrame, b: BestDesigns) -> str:
    """``worst +1.0 ± 2.0 % (at engine speed = 4000 rpm), mean +3.1 %``."""
    worst = table.loc[table["dV"].idxmin()]
    where = f" (at {_point(b, worst)})" if b.points and b.n_points > 1 else ""
    mean = f", mean {table['dV'].mean():+.1f} %" if b.n_points > 1 else ""
    return f"worst {_pm(worst['dV'], worst['se'])}{where}{mean}"


def _robust_line(b: BestDesigns) -> str:
    every = f"at every one of the {b.n_points} operating points" if b.n_points > 1 else "at the operating point"
    if b.robust.empty:
        return f"best {every}: none, {b.robust_reason}"
    design = _values(b, b.robust.iloc[0], b.design) if b.design else "the configured design"
    among = f" (of {b.n_complete} designs ok at all of them)" if b.design else ""
    return f"best {every}{among}: {design}: {_worst(b.robust, b)}"


def _default_worst_line(b: BestDesigns) -> str:
    name = "default design" if b.default_exact or not b.design else "nearest to the default design"
    given = ", ".join(
        f"{display(c, b.units).symbol or c} = {number(v * display(c, b.units).scale, decimals([v * display(c, b.units).scale], 3))}"
        for c, v in b.default_design.items()
    )
    label = f"{name}" + (f" ({given})" if given else "")
    failed = b.default[(b.default["status"] != "ok") | ~np.isfinite(b.default["dV"])]
    if len(failed):
        where = f" at {_point(b, failed.iloc[0])}" if b.points else ""
        return f"{label}: no value{where} ({str(failed.iloc[0]['status']).replace('_', ' ')})"
    return f"{label}: {_worst(b.default, b)}"
