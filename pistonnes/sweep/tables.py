"""A chunk's rows: from the kernels' results to the sweep's tables (host-side pandas, no
Warp, no files).

- ``baselines.parquet``: one row per operating point (op_id), the swept parameters that
  define it, and the 2-DOF metrics (baseline_frame);
- ``designs/``: one row per design (design_id, op_id), its swept parameters, the
  metrics of its model (3-DOF with one pendulum; with n, each pendulum's metrics under
  numbered names, ``gamma_peak_1`` .. ``gamma_peak_n``), the improvements over its
  baseline and the baseline's metrics as ``base_*`` (design_frame); without an absorber
  a design's row is its baseline's (_baseline_rows).

Units of the swept parameters come from the config schema (parameter_units); those of
the metrics from pistonnes.io.parquet.UNITS.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..config import column_of, field_spec
from ..layout import METRIC_NAMES
from ..statistics import PENDULUM_ONLY, improvement_columns, metric_columns
from .grid import Chunk, Grid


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


def baseline_frame(grid: Grid, chunk: Chunk, res) -> pd.DataFrame:
    """Rows of a chunk of operating points from its 2-DOF BatchResult."""
    df = metric_columns(res.stats, res.flags, False).drop(
        columns=[*(m + suffix for m in PENDULUM_ONLY for suffix in ("", "_std", "_se")), "bore_margin"]
    )
    scenario = _scenario_columns(grid, chunk, ("drive", "piston"))
    values = {column_of(name): v for name, v in chunk.values.items() if name.split(".")[-1] not in scenario}
    lead = pd.DataFrame({"op_id": chunk.ids, **values, **scenario})
    return pd.concat([lead, df], axis=1)


def design_frame(grid: Grid, chunk: Chunk, res, baselines: pd.DataFrame) -> pd.DataFrame:
    """Rows of a chunk of designs from its BatchResult (of the model it ran: one
    pendulum's columns plain, n pendulums' numbered, ``gamma_peak_2``) and the baselines
    table (indexed by op_id)."""
    metrics = metric_columns(res.stats, res.flags, res.model)
    base = baselines.iloc[chunk.op_id].reset_index(drop=True)
    lead = pd.DataFrame(
        {
            "design_id": chunk.ids,
            "op_id": chunk.op_id,
            **{a.column: chunk.values[a.name] for a in grid.axes},
            **_scenario_columns(grid, chunk, ("drive", "piston", "initial")),
        }
    )
    improvements = improvement_columns(metrics, base)
    base_cols = {
        "base_" + c: base[c]
        for c in base.columns
        if c in METRIC_NAMES or c.endswith(("_std", "_se")) or c in ("status", "cycles", "stationary", "warmup_used")
    }
    return pd.concat([lead, metrics, improvements, pd.DataFrame(base_cols)], axis=1)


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
