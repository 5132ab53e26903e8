"""A chunk's rows: from the kernels' results to the sweep's tables (host-side pandas, no
Warp, no files).

- ``baselines.parquet``: one row per operating point (op_id), the swept parameters that
  define it, and the 2-DOF metrics (baseline_frame);
- ``designs/``: one row per design (design_id, op_id), its swept parameters, the
  metrics of its model (3-DOF with one pendulum; with n, each pendulum's metrics under
  numbered names, ``gamma_peak_1`` .. ``gamma_peak_n``), the improvements over its
  baseline and the baseline's metrics as ``base_*`` (design_frame); without an absorber
  a design's row is its baseline's (_baseline_rows);
- with ``[solver] replicates`` k >= 2, a row is the summary of the design's k starts
  (statistics.replicate_summary, improvements paired by replicate), and
  ``replicates/`` (``baseline_replicates.parquet``) holds one row per start: design_id
  (op_id), replicate, the start [m, m, rad], that start's own metrics and improvement
  (design_tables, baseline_tables).

Units of the swept parameters come from the config schema (parameter_units); those of
the metrics from pistonnes.io.parquet.UNITS.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pistonnes.analysis.estimates import (
    PENDULUM_ONLY,
    improvement_columns,
    metric_columns,
    replicate_improvements,
    replicate_summary,
)
from pistonnes.config import column_of, field_spec
from pistonnes.model.layout import BASELINE, METRIC_NAMES
from pistonnes.solver.starts import START_COLUMNS, chunk_initial
from pistonnes.sweep.grid import Chunk, Grid

BASE_COLUMNS = ("status", "cycles", "stationary", "warmup_used", "replicates")  # a design's base_* besides the metrics


def parameter_units(grid: Grid) -> dict[str, str]:
    """Unit of each swept parameter's column ('1' for a dimensionless one), and of each
    scenario parameter's."""
    units = {}
    for a in grid.axes:
        u = field_spec(a.name)["unit"]
        units[a.column] = "1" if u == "-" else u
    if grid.scenarios is not None:
        units["scenario"] = "1"
        for x in grid.scenarios.uncertain:
            units[x.column] = x.unit()
    return units


def scenario_metadata(grid: Grid) -> dict:
    """What the ``scenario`` column means: the spec (distributions, n, seed), what a
    scenario changes, and its parameters' columns."""
    s = grid.scenarios
    return {"spec": s.to_dict(), "kind": s.kind, "columns": s.columns, "n": s.n, "replicate": grid.replicate}


def _scenario_columns(grid: Grid, chunk: Chunk, kinds) -> dict[str, np.ndarray]:
    if grid.scenarios is None:
        return {}
    out = {"scenario": chunk.scenario}
    for x in grid.scenarios.uncertain:
        if x.kind in kinds:
            out[x.column] = chunk.values[x.name]
    return out


def _metrics(grid: Grid, chunk: Chunk, res, model) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """A chunk's metric columns per row of the chunk, and per replicate where ``[solver]
    replicates`` k >= 2 (replicate_summary; with the replicates' starts); with k = 1 the
    one run's, with ``capture_probability`` from its end, ``<metric>_sd_starts`` null."""
    rows = metric_columns(res.stats, res.flags, model)
    k = grid.base.solver.replicates
    if k == 1:
        extra = {name + "_sd_starts": np.full(len(rows), np.nan) for name in model.metric_names}
        end = rows["locked_end"].to_numpy(dtype=np.float64, na_value=np.nan)
        extra.update(capture_probability=end, replicates=np.ones(len(rows), dtype=np.int64))
        return pd.concat([rows, pd.DataFrame(extra, copy=False)], axis=1), None
    per_design, per_replicate = replicate_summary(rows, k, model)
    starts = chunk_initial(grid, chunk)
    for j, name in enumerate(START_COLUMNS):
        per_replicate.insert(1 + j, name, starts[:, j])
    return per_design, per_replicate


def baseline_tables(grid: Grid, chunk: Chunk, res) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """Rows of a chunk of operating points from its 2-DOF BatchResult, and with k >= 2
    replicates their replicates' rows (op_id, replicate, the start's eccentricities,
    metrics; op-major)."""
    metrics, replicates = _metrics(grid, chunk, res, BASELINE)
    pendulum = [m + suffix for m in PENDULUM_ONLY for suffix in ("", "_std", "_se", "_sd_starts")]
    lock = ["bore_margin", "locked_share", "locked_end", "capture_probability"]
    df = metrics.drop(columns=[*pendulum, *lock])
    scenario = _scenario_columns(grid, chunk, ("drive", "piston"))
    values = {column_of(name): v for name, v in chunk.values.items() if name.split(".")[-1] not in scenario}
    lead = pd.DataFrame({"op_id": chunk.ids, **values, **scenario})
    if replicates is not None:
        k = grid.base.solver.replicates
        keep = [c for c in replicates.columns if c not in (*pendulum, *lock, "start_gamma")]
        replicates = pd.concat(
            [pd.DataFrame({"op_id": np.repeat(chunk.ids, k)}), replicates[keep].reset_index(drop=True)], axis=1
        )
    return pd.concat([lead, df], axis=1), replicates


def baseline_frame(grid: Grid, chunk: Chunk, res) -> pd.DataFrame:
    """Rows of a chunk of operating points from its 2-DOF BatchResult."""
    return baseline_tables(grid, chunk, res)[0]


def _base_replicate_rows(base_replicates: pd.DataFrame, op_id: np.ndarray, k: int) -> pd.DataFrame:
    """The baseline replicates of each design's operating point, aligned with its own
    (replicate r of design i at row i k + r); ``base_replicates`` op-major, every op_id."""
    at = np.repeat(np.asarray(op_id, dtype=np.int64) * k, k) + np.tile(np.arange(k), len(op_id))
    return base_replicates.iloc[at].reset_index(drop=True)


def design_tables(
    grid: Grid, chunk: Chunk, res, baselines: pd.DataFrame, base_replicates: pd.DataFrame | None = None
) -> tuple[pd.DataFrame, pd.DataFrame | None]:
    """Rows of a chunk of designs from its BatchResult (of the model it ran: one
    pendulum's columns plain, n pendulums' numbered, ``gamma_peak_2``) and the baselines
    table (indexed by op_id); with k >= 2 replicates, also its replicates' rows (design_id,
    op_id, replicate, the start, each replicate's metrics and improvement over the
    baseline's same replicate), from the baselines' replicates (op-major, every op_id)."""
    metrics, replicates = _metrics(grid, chunk, res, res.model)
    base = baselines.iloc[chunk.op_id].reset_index(drop=True)
    lead = pd.DataFrame(
        {
            "design_id": chunk.ids,
            "op_id": chunk.op_id,
            **{a.column: chunk.values[a.name] for a in grid.axes},
            **_scenario_columns(grid, chunk, ("drive", "piston", "initial")),
        }
    )
    if replicates is None:
        improvements = improvement_columns(metrics, base)
    else:
        k = grid.base.solver.replicates
        base_rows = _base_replicate_rows(base_replicates, chunk.op_id, k)
        improvements = replicate_improvements(metrics, base, replicates, base_rows, k)
        own = improvement_columns(replicates, base_rows)
        ids = pd.DataFrame({"design_id": np.repeat(chunk.ids, k), "op_id": np.repeat(chunk.op_id, k)})
        replicates = pd.concat([ids, replicates.reset_index(drop=True), own], axis=1)
    base_cols = {
        "base_" + c: base[c]
        for c in base.columns
        if c in METRIC_NAMES or c.endswith(("_std", "_se", "_sd_starts")) or c in BASE_COLUMNS
    }
    return pd.concat([lead, metrics, improvements, pd.DataFrame(base_cols)], axis=1), replicates


def design_frame(grid: Grid, chunk: Chunk, res, baselines: pd.DataFrame, base_replicates=None) -> pd.DataFrame:
    """design_tables' rows of the designs alone."""
    return design_tables(grid, chunk, res, baselines, base_replicates)[0]


def _baseline_rows(grid: Grid, chunk: Chunk, baselines: pd.DataFrame) -> pd.DataFrame:
    """Without an absorber a design is its operating point: its rows are the baseline's."""
    base = baselines.iloc[chunk.op_id].reset_index(drop=True).drop(columns=["op_id"])
    for a in grid.axes:
        base = base.drop(columns=[a.column])
    for column in _scenario_columns(grid, chunk, ("drive", "piston")):
        base = base.drop(columns=[column])
    lead = pd.DataFrame(
        {
            "design_id": chunk.ids,
            "op_id": chunk.op_id,
            **{a.column: chunk.values[a.name] for a in grid.axes},
            **_scenario_columns(grid, chunk, ("drive", "piston", "initial")),
        }
    )
    return pd.concat([lead, base], axis=1)
