"""``pistonnes best``: which designs of a finished sweep to pick, with their errors.

For one criterion M (``dV_M``, the improvement over the 2-DOF baseline [%], + better):

- per operating point (each value of the swept drive and piston axes, e.g. each
  speed; the one configured point when none is swept), the ``n`` best designs among
  those that are ``ok`` and *significantly* better (ΔV > 0 and ``dV_*_significant``: |ΔV|
  beyond Student's t at 2 sigma for the replicates, 2.43 se at 8; 2 se for one start);
- the robust design: among the designs (values of the swept absorber axes) that are
  ``ok`` with a value at every operating point, the one whose worst point is best
  (max over designs of the min over points), with that worst value ± se;
- the default design beside them: the config's own absorber values where the sweep
  ran them, else the one swept design nearest to them (in units of each axis' span,
  ties to the smaller values: ``_default``), the same design at every operating point,
  which the text names.

Every selection is a maximum over noisy estimates, so the values picked are biased
upward by up to a few standard errors; the text says so. The picks' rows can be
integrated again on a fresh set of starts (pistonnes.sweep.reevaluate), which their
choice did not see: ``with_reevaluation`` sets those unbiased values beside the search's
(columns ``dV_fresh``, ``se_fresh``, ``significant_fresh``, ``status_fresh``), and the
text shows both. ``best_designs`` reads a
table (a DataFrame, or a finished sweep's dataset through ``DatasetRows``: only the
columns it needs, in one scan) column by column as numpy, codes each row's operating
point and design, computes the picks over the codes, and returns only the rows it shows
as tables; ``best_text`` renders them with model.display's names and units.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from pistonnes.analysis.table_rows import DatasetRows, FrameRows
from pistonnes.config import value_in_dict
from pistonnes.config.plots import MAX_BEST_N
from pistonnes.errors import QueryError
from pistonnes.io.dataset import finished_designs, finished_metadata
from pistonnes.model.display import display, number, parameter_decimals, shown, value_se
from pistonnes.model.metrics import criteria

CRITERIA = criteria()  # what designs can be ranked by: the metrics table's, with an improvement dV_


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
    reevaluation: Reevaluation | None = None  # the picks integrated again (with_reevaluation)
    not_reevaluated: str = ""  # why the picks were not re-evaluated, where that was asked

    def pick_ids(self, short: bool = False) -> np.ndarray:
        """The design_id of every row the answer shows with a value (ok): the best at
        each point, the robust design's and the default's rows; ``short``: the last two
        alone (the sweep's summary). Empty where the table has no design_id."""
        tables = (self.robust, self.default) if short else (self.best, self.robust, self.default)
        ids = []
        for t in tables:
            if "design_id" in t and len(t):
                shown = np.isfinite(t["dV"].to_numpy(dtype=float))
                if "status" in t:
                    shown &= t["status"].to_numpy() == "ok"
                ids.append(t["design_id"].to_numpy(dtype=np.int64)[shown])
        return np.unique(np.concatenate(ids)) if ids else np.array([], dtype=np.int64)


@dataclass(frozen=True)
class Reevaluation:
    """What integrating the picks again on a fresh set of starts did."""

    fresh: int  # the fresh set: Grid.replicate (the sweep's own is 0)
    starts: str  # the set's starts in words, e.g. "the piston started 1 nm off centre"
    rows: int  # design rows integrated again (each a design at one operating point)
    baselines: int  # 2-DOF baselines integrated again (one per operating point of a pick)
    device: str  # where (the integrator's description)
    wall_s: float  # how long it took, kernels' compile or load included [s]


def with_reevaluation(b: BestDesigns, rows: pd.DataFrame, info: Reevaluation) -> BestDesigns:
    """``b`` with each shown row's re-evaluated value beside its own, matched by
    design_id: ``rows`` are designs-table rows (design_id, status, dV_M, its se and
    significance) of the picks integrated on the fresh set; a row not among them (not
    ok in the search, or left out of a short answer) gets no value and status
    ``not re-evaluated``."""
    dv = f"dV_{b.metric}"
    by_id = rows.set_index("design_id")

    def attach(table: pd.DataFrame) -> pd.DataFrame:
        if "design_id" not in table or table.empty:
            return table
        at = by_id.reindex(table["design_id"].to_numpy())
        out = table.copy()
        out["dV_fresh"] = at[dv].to_numpy(dtype=float)
        out["se_fresh"] = at[f"{dv}_se"].to_numpy(dtype=float)
        out["significant_fresh"] = at[f"{dv}_significant"].astype("boolean").to_numpy(dtype=bool, na_value=False)
        status = at["status"].astype(object).to_numpy()
        out["status_fresh"] = np.where(pd.isna(status), "not re-evaluated", status.astype(str))
        return out

    return replace(b, best=attach(b.best), robust=attach(b.robust), default=attach(b.default), reevaluation=info)


def best_from_folder(folder: Path, metric: str = "severity_top", n: int = 3) -> BestDesigns:
    """best_designs of the finished sweep in ``folder``, read column by column (only
    those the answer needs; the rows it shows are taken from the dataset at the end), so
    that a sweep of ten million designs is answered in seconds in a few hundred MB."""
    designs_dir, _ = finished_designs(folder)
    meta = finished_metadata(folder)
    rows = DatasetRows(designs_dir)
    return best_designs(rows, meta["axes"], meta["config"], meta.get("units", {}), metric, n)


def _point_axis(axis: dict) -> bool:
    """An axis that changes the operating point (drive or piston), not the design."""
    return axis.get("kind", "drive" if axis["column"] == "speed_rpm" else "absorber") != "absorber"


@dataclass(frozen=True)
class _Groups:
    """Each row's group over some columns: ``code`` (0.. in order of first appearance,
    as pandas' factorize), and per column each row's value code and the distinct values."""

    code: np.ndarray
    column_codes: list[np.ndarray]
    uniques: list[np.ndarray]

    def values(self, rows: np.ndarray) -> list[np.ndarray]:
        """The columns' values at ``rows``."""
        return [u[k[rows]] for k, u in zip(self.column_codes, self.uniques, strict=True)]


def _codes(rows: FrameRows, columns: list[str]) -> _Groups:
    code = np.zeros(rows.n, dtype=np.int64)
    column_codes, uniques = [], []
    for column in columns:
        k, u = pd.factorize(rows.column(column))
        code = pd.factorize(code * len(u) + k)[0] if uniques else k.astype(np.int64)
        column_codes.append(k.astype(np.int32) if len(u) < 2**31 else k)
        uniques.append(np.asarray(u, dtype=float))
    return _Groups(code, column_codes, uniques)


def _first_rows(codes: np.ndarray) -> np.ndarray:
    """The first row of each code, codes numbered in order of first appearance."""
    if not len(codes):
        return np.array([], dtype=np.int64)
    reached = np.maximum.accumulate(codes)
    return np.concatenate([[0], np.flatnonzero(np.diff(reached)) + 1])


def best_designs(
    designs, axes: list[dict], config: dict, units: dict, metric: str = "severity_top", n: int = 3
) -> BestDesigns:
    """The best designs per operating point, the robust design and the default design
    for criterion ``metric`` of a sweep's ``designs`` table (a DataFrame, or the
    FrameRows/DatasetRows of one; see the module doc). Vectorised over the rows: a
    group code a row, then only the few rows the answer shows become a table."""
    if metric not in CRITERIA:
        raise QueryError(f"metric {metric!r}: expected one of {', '.join(CRITERIA)}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise QueryError(f"n = {n}: expected an integer >= 1 (designs listed per operating point)")
    if n > MAX_BEST_N:
        raise QueryError(f"n = {n}: expected an integer from 1 to {MAX_BEST_N:,} (designs listed per operating point)")
    rows = designs if isinstance(designs, FrameRows) else FrameRows(designs)
    dv = f"dV_{metric}"
    if dv not in rows.names:
        raise QueryError(
            f"the dataset holds no {dv}: the sweep ran without the absorber; expected a sweep with [absorber] enabled = true"
        )
    points = [a["column"] for a in axes if _point_axis(a)]
    if "scenario" in rows.names:  # each scenario sample is an operating point ([sweep.scenarios])
        points.append("scenario")
    design = [a["column"] for a in axes if not _point_axis(a)]
    sampled = frozenset(a["column"] for a in axes if a.get("sampled"))
    rows.load([*points, *design, "design_id", "status", dv, f"{dv}_se", f"{dv}_significant"])
    values = rows.column(dv)
    valid = rows.ok() & np.isfinite(values)
    better = valid & rows.column(f"{dv}_significant") & (values > 0)
    point = _codes(rows, points).code
    n_points = int(point.max()) + 1 if points and rows.n else 1
    designs_of = _codes(rows, design)
    table = _Table(rows, points, design, metric)
    best = _top(table.of(_top_candidates(point, values, better, n, n_points)), points, design, n)
    robust, reason, n_complete = _robust(table, values, valid, designs_of, n_points, bool(sampled & set(design)))
    default_design = {a["column"]: _config_value(config, a["name"]) for a in axes if not _point_axis(a)}
    default, exact = _default(table, point, designs_of, default_design)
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
        baseline=_baseline(rows, metric, points, point),
        units=units,
        sampled=sampled,
        n_points=n_points,
    )


@dataclass(frozen=True)
class _Table:
    """Rows of the designs table as the answer's tables hold them: the point and design
    columns, ``dV``, ``se``, ``significant`` and ``status`` of the criterion."""

    rows: FrameRows
    points: list[str]
    design: list[str]
    metric: str

    @property
    def ids(self) -> list[str]:
        """``design_id`` where the table has it (a sweep's dataset does)."""
        return ["design_id"] if "design_id" in self.rows.names else []

    def of(self, index: np.ndarray) -> pd.DataFrame:
        dv = f"dV_{self.metric}"
        names = [
            c
            for c in (*self.points, *self.design, "design_id", dv, f"{dv}_se", f"{dv}_significant", "status")
            if c in self.rows.names
        ]
        picked = self.rows.take(np.asarray(index, dtype=np.int64), list(dict.fromkeys(names)))
        out = picked[[*self.points, *self.design]].copy()
        if "design_id" in picked:  # which row of the sweep: what a re-evaluation integrates again
            out["design_id"] = picked["design_id"].to_numpy(dtype=np.int64)
        out["dV"] = picked[dv].to_numpy(dtype=float)
        out["se"] = picked[f"{dv}_se"].to_numpy(dtype=float)
        out["significant"] = picked[f"{dv}_significant"].astype("boolean").to_numpy(dtype=bool, na_value=False)
        out["status"] = picked["status"].astype(str).to_numpy() if "status" in picked else "ok"
        return out


def _config_value(config: dict, name: str) -> float:
    return float(value_in_dict(config, name))


def _ordered(df: pd.DataFrame, design: list[str]) -> pd.DataFrame:
    """Best first; ties in the order of the design values, so the answer is unique."""
    return df.sort_values(["dV", *design], ascending=[False] + [True] * len(design), kind="stable")


def _top_candidates(point: np.ndarray, values: np.ndarray, better: np.ndarray, n: int, n_points: int) -> np.ndarray:
    """The rows among ``better`` whose value is at least the n-th largest of their
    operating point (ties at the n-th kept): every row the top n can hold, in row order."""
    index = np.flatnonzero(better)
    if not len(index):
        return index
    at, v = point[index], values[index]
    order = np.lexsort((-v, at))  # by point, best first
    at_sorted = at[order]
    starts = np.flatnonzero(np.concatenate([[True], at_sorted[1:] != at_sorted[:-1]]))
    ends = np.concatenate([starts[1:], [len(order)]])
    nth = v[order][np.minimum(starts + n - 1, ends - 1)]  # each point's n-th best (or its last)
    threshold = np.full(n_points, np.inf)
    threshold[at_sorted[starts]] = nth
    return index[v >= threshold[at]]


def _top(better: pd.DataFrame, points: list[str], design: list[str], n: int) -> pd.DataFrame:
    columns = [*points, "rank", *design, "dV", "se", *(["design_id"] if "design_id" in better else [])]
    if better.empty:
        return pd.DataFrame(columns=columns)
    ordered = _ordered(better, design)
    top = ordered.groupby(points, sort=True).head(n) if points else ordered.head(n)
    top = top.sort_values([*points, "dV"], ascending=[True] * len(points) + [False], kind="stable")
    ranks = top.groupby(points, sort=False).cumcount() + 1 if points else np.arange(1, len(top) + 1)
    return top.assign(rank=ranks)[columns].reset_index(drop=True)


def _robust(table: _Table, values, valid, designs_of: _Groups, n_points: int, sampled: bool):
    """(the robust design at each point, why there is none, designs ok at every point):
    per design its count of ok points, worst and mean value, from the group codes."""
    points, design = table.points, table.design
    columns = [*points, *design, "dV", "se", "significant", *table.ids]
    if not design:  # no absorber axis: the only design is the config's, ok everywhere or not
        index = np.flatnonzero(valid)
        complete = table.of(index) if len(index) == n_points else table.of(index[:0])
        reason = "" if len(complete) else "the design is not ok at every operating point"
        return complete[columns].reset_index(drop=True), reason, 1 if len(complete) else 0
    pick = designs_of.code
    n_designs = int(pick.max()) + 1 if len(pick) else 0
    count = np.bincount(pick[valid], minlength=n_designs)
    complete = count == n_points
    if not complete.any():
        why = "no design was run and ok at every operating point"
        if sampled:
            why += " (sampled designs differ from one grid point to the next)"
        return pd.DataFrame(columns=columns), why, 0
    worst = np.full(n_designs, np.inf)
    np.minimum.at(worst, pick[valid], values[valid])
    mean = np.bincount(pick[valid], weights=values[valid], minlength=n_designs) / np.maximum(count, 1)
    best_worst = worst[complete].max()
    tied = complete & (worst == best_worst)
    tied &= mean == mean[tied].max()
    # ties in the order of the design values, as best first
    first = _first_rows(pick)[np.flatnonzero(tied)]
    candidates = pd.DataFrame(dict(zip(design, designs_of.values(first), strict=True))).assign(
        _code=np.flatnonzero(tied)
    )
    chosen = int(candidates.sort_values(design, kind="stable")["_code"].iloc[0])
    robust = table.of(np.flatnonzero(valid & (pick == chosen)))
    robust = robust.sort_values(points, kind="stable") if points else robust
    return robust[columns].reset_index(drop=True), "", int(complete.sum())


def _default(table: _Table, point, designs_of: _Groups, want: dict):
    """The default design's row at each point and whether it is the config's own.

    One design for the whole answer: the swept design (a distinct set of values of the
    design axes) nearest to the config's values ``want``, by the sum over the design
    axes of ((value - config's value) / the axis' span)² (span 1 where an axis has one
    value), rounded to 12 decimals; of designs equally near, the one with the smaller
    value of the first design axis, then of the next. That is the config's own design
    where the sweep ran it (distance 0). At an operating point where that design was not
    run its row holds the design's values, no dV or se, status ``not run`` and
    design_id -1 (no row of the dataset)."""
    points, design = table.points, table.design
    columns = [*points, *design, "dV", "se", "significant", "status", *table.ids]
    if not design:
        return table.of(np.arange(table.rows.n))[columns].reset_index(drop=True), True
    pick = designs_of.code
    first = _first_rows(pick)
    if not len(first):  # no row at all
        return table.of(first)[columns].reset_index(drop=True), False
    values = designs_of.values(first)  # each design's values, by its code
    distance = np.zeros(len(first))
    for c, u, v in zip(design, designs_of.uniques, values, strict=True):
        span = float(np.ptp(u)) or 1.0
        distance += ((v - want[c]) / span) ** 2
    distance = np.round(distance, 12)
    chosen = int(np.lexsort((*values[::-1], distance))[0])  # np.lexsort sorts by its last key first
    rows = np.flatnonzero(pick == chosen)
    _, first_at = np.unique(point[rows], return_index=True)  # its first row at each point where it ran
    rows = rows[first_at]
    default = table.of(rows)
    n_points = int(point.max()) + 1
    missing = _first_rows(point)[np.setdiff1d(np.arange(n_points), point[rows])]
    if len(missing):  # points where it was not run: their point values, the design's own
        absent = table.of(missing)
        for c, v in zip(design, values, strict=True):
            absent[c] = v[chosen]
        absent["dV"], absent["se"], absent["significant"], absent["status"] = np.nan, np.nan, False, "not run"
        if "design_id" in absent:
            absent["design_id"] = np.int64(-1)
        default = pd.concat([default, absent], ignore_index=True)
    default = default.sort_values(points, kind="stable") if points else default
    exact = bool(np.isclose(distance[chosen], 0.0, atol=1e-24))
    return default[columns].reset_index(drop=True), exact


def _baseline(rows: FrameRows, metric: str, points: list[str], point: np.ndarray) -> pd.DataFrame:
    """The 2-DOF baseline's value of ``metric`` and its se at each point (NaN if absent):
    the first row of each point's."""
    first = _first_rows(point) if points else np.array([0][: min(rows.n, 1)])
    names = [c for c in (f"base_{metric}", f"base_{metric}_std", "base_cycles") if c in rows.names]
    frame = rows.take(first, list(dict.fromkeys([*points, *names])))
    base = frame[f"base_{metric}"].to_numpy(dtype=float) if f"base_{metric}" in frame else np.full(len(frame), np.nan)
    if f"base_{metric}_std" in frame and "base_cycles" in frame:
        se = frame[f"base_{metric}_std"].to_numpy(dtype=float) / np.sqrt(frame["base_cycles"].to_numpy(dtype=float))
    else:
        se = np.full(len(frame), np.nan)
    out = frame[points].assign(value=base, se=se)
    return out.sort_values(points, kind="stable").reset_index(drop=True) if points else out.reset_index(drop=True)


# --- text -----------------------------------------------------------------------------


def _pm(dv: float, se: float) -> str:
    if not np.isfinite(dv):
        return "no value"
    return f"{dv:+.1f} ± {se:.1f} %" if np.isfinite(se) else f"{dv:+.1f} % (no se)"


def _values(b: BestDesigns, row, columns: list[str]) -> str:
    """``k_t = 67 N m/rad³, c_t = 0.01 N m s/rad``: rounded as the axis' swept values
    (a value that a few digits write in full: μ = 0.125, display.parameter_decimals)."""
    parts = []
    for c in columns:
        d = display(c, b.units)
        v = float(row[c]) * d.scale
        digits = parameter_decimals([v], 3) if c in b.sampled else _digits(b, c)
        parts.append(f"{d.symbol or d.name} = {number(v, digits)} {d.unit}".rstrip())
    return ", ".join(parts)


def _digits(b: BestDesigns, column: str) -> int:
    values = pd.concat([t[column] for t in (b.best, b.robust, b.default) if column in t and len(t)])
    return parameter_decimals(shown(column, values.unique(), b.units))


def _point(b: BestDesigns, row) -> str:
    return _values(b, row, b.points) if b.points else "the configured operating point"


def _significance(row) -> str:
    return "" if bool(row["significant"]) else " (not significant)"


def best_text(b: BestDesigns, folder: str | Path | None = None, short: bool = False) -> str:
    """The answer as text: per point the best designs and the default's value, then the
    robust design against the default; ``short``: the two summary lines and where the
    rest is (``pistonnes best FOLDER``). Re-evaluated (b.reevaluation), each value has
    its re-evaluated one beside it (``search | re-evaluated``), and the short lines lead
    with the re-evaluated value, which is the unbiased one."""
    d = display(b.metric)
    head = f"best designs for {d.name}: ΔV [%] ± 1 se, + = better than the 2-DOF piston"
    fresh = f"re-evaluated on fresh starts (set {b.reevaluation.fresh})" if b.reevaluation else ""
    if short:
        lines = [f"  {head}" + (f"; {fresh} | as the search saw it" if fresh else "") + ":"]
    else:
        lines = [
            f"pistonnes best: {head}; significant: |ΔV| beyond Student's t at 2σ (2.43 se for 8 starts)"
            + (f"; search | {fresh}" if fresh else "")
        ]
    indent = "    " if short else "  "
    if not short:
        for _, point in _point_rows(b):
            lines.append(f"  at {_point(b, point)}{_baseline_text(b, point)}:")
            ranked = _matching(b.best, b.points, point)
            if ranked.empty:
                lines.append("    no design is significantly better here")
            for _, r in ranked.iterrows():
                value = _pm(r["dV"], r["se"]) + _fresh_value(b, r)
                lines.append(f"    {int(r['rank'])}. {_values(b, r, b.design)}: {value}")
            for _, r in _matching(b.default, b.points, point).iterrows():
                lines.append(f"    {_default_name(b, r)}: {_default_value(r)}{_fresh_value(b, r)}")
    lines.append(indent + _robust_line(b, short))
    lines.append(indent + _default_worst_line(b, short))
    if short:
        if b.not_reevaluated:
            lines.append(f"{indent}not re-evaluated: {b.not_reevaluated}")
        where = f"pistonnes best {folder}" if folder else "pistonnes best"
        lines.append(f"{indent}the best designs at each operating point: {where}")
    else:
        lines.append(
            "  Each pick is a maximum over noisy estimates: its search ΔV is biased upward by up to a few standard errors."
            if b.reevaluation
            else "  Each pick is a maximum over noisy estimates: its ΔV is biased upward by up to a few standard errors."
        )
        if b.reevaluation:
            lines.append("  " + _reevaluation_note(b.reevaluation))
        elif b.not_reevaluated:
            lines.append(f"  Not re-evaluated: {b.not_reevaluated.rstrip('.')}.")
    return "\n".join(lines)


def _reevaluation_note(r: Reevaluation) -> str:
    rows = f"{r.rows} design row{'s' if r.rows != 1 else ''}"
    points = f"{r.baselines} operating point{'s' if r.baselines != 1 else ''}"
    return (
        f"Re-evaluated: the {rows} shown integrated again, with the 2-DOF baselines of their {points}, "
        f"on fresh starts (set {r.fresh}: {r.starts}) that their choice did not see, so that ΔV is not biased "
        f"({r.device}, {r.wall_s:.1f} s; --no-reevaluate skips it)."
    )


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


def _fresh_value(b: BestDesigns, row) -> str:
    """`` | +1.2 ± 2.9 %``: a row's re-evaluated value ('' without a re-evaluation)."""
    if b.reevaluation is None or "status_fresh" not in row:
        return ""
    if row["status_fresh"] != "ok":
        return f" | no value ({str(row['status_fresh']).replace('_', ' ')})"
    mark = "" if bool(row["significant_fresh"]) else " (not significant)"
    return f" | {_pm(row['dV_fresh'], row['se_fresh'])}{mark}"


def _worst(table: pd.DataFrame, b: BestDesigns, fresh: bool = False) -> str:
    """``worst +1.0 ± 2.0 % (at engine speed = 4000 rpm), mean +3.1 %``: of the search's
    values, or ``fresh`` of the re-evaluated ones (``no value at ... (diverged)`` where
    one is missing)."""
    dv, se, status = ("dV_fresh", "se_fresh", "status_fresh") if fresh else ("dV", "se", "status")
    if fresh or status in table:
        failed = table[(table[status] != "ok") | ~np.isfinite(table[dv])]
        if len(failed):
            where = f" at {_point(b, failed.iloc[0])}" if b.points and b.n_points > 1 else ""
            return f"no value{where} ({str(failed.iloc[0][status]).replace('_', ' ')})"
    worst = table.loc[table[dv].idxmin()]
    where = f" (at {_point(b, worst)})" if b.points and b.n_points > 1 else ""
    mean = f", mean {table[dv].mean():+.1f} %" if b.n_points > 1 else ""
    return f"worst {_pm(worst[dv], worst[se])}{where}{mean}"


def _search_and_fresh(table: pd.DataFrame, b: BestDesigns, short: bool) -> str:
    """The search's worst and mean beside the re-evaluated ones: the re-evaluated first
    in the short lines (the sweep's summary), the search's first in the full answer."""
    search = _worst(table, b)
    if b.reevaluation is None or "status_fresh" not in table:
        return search
    fresh = _worst(table, b, fresh=True)
    return f"re-evaluated {fresh} | search {search}" if short else f"{search} | re-evaluated {fresh}"


def _robust_line(b: BestDesigns, short: bool = False) -> str:
    every = f"at every one of the {b.n_points} operating points" if b.n_points > 1 else "at the operating point"
    if b.robust.empty:
        return f"best {every}: none, {b.robust_reason}"
    design = _values(b, b.robust.iloc[0], b.design) if b.design else "the configured design"
    among = f" (of {b.n_complete} designs ok at all of them)" if b.design else ""
    return f"best {every}{among}: {design}: {_search_and_fresh(b.robust, b, short)}"


def _default_worst_line(b: BestDesigns, short: bool = False) -> str:
    """The default design over the points: ``default design (k_t = 65, c_t = 0.01):
    worst ...``, or where the sweep did not run it ``nearest to the default (k_t = 47.5,
    c_t = 0.01, not run): k_t = 30 N m/rad³, c_t = 0.01 N m s/rad: worst ...``, naming
    the one design that stands in for it at every point."""
    given = ", ".join(
        f"{display(c, b.units).symbol or c} = {number(v * display(c, b.units).scale, parameter_decimals([v * display(c, b.units).scale], 3))}"
        for c, v in b.default_design.items()
    )
    if b.default_exact or not b.design or b.default.empty:
        label = "default design" + (f" ({given})" if given else "")
    else:
        label = f"nearest to the default ({given}, not run): {_values(b, b.default.iloc[0], b.design)}"
    failed = b.default[(b.default["status"] != "ok") | ~np.isfinite(b.default["dV"])]
    if len(failed):
        where = f" at {_point(b, failed.iloc[0])}" if b.points else ""
        return f"{label}: no value{where} ({str(failed.iloc[0]['status']).replace('_', ' ')})"
    return f"{label}: {_search_and_fresh(b.default, b, short)}"
