"""Parquet tables with their units, written atomically.

Each column's unit is in its Arrow field metadata (``unit``) and, all together, in the
schema metadata under ``pistonnes.units`` (JSON); the schema metadata also carries the
resolved config and its hash, the versions of pistonnes and warp, the device and the
precision. Float NaN is written as null: a missing value never becomes a number.
Boolean columns (``dV_*_significant``: null where there is no value) carry the pandas
schema metadata that makes ``pd.read_parquet`` give them pandas' nullable ``boolean``
dtype, so that ``df[df.dV_severity_top_significant]`` masks (null as False) instead of
raising on an object column of True/False/None; polars and DuckDB read them as their
own nullable booleans either way.
Files are written beside their target and moved into place with ``os.replace``, so a
reader sees either the old file or the whole new one.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from pistonnes.io.atomic import replacing
from pistonnes.model.layout import HISTORY, MAX_ABSORBERS, METRICS, pendulums
from pistonnes.model.metrics import criteria

UNITS: dict[str, str] = {
    "t": "s",
    "theta_deg": "deg",
    "omega": "rad/s",
    "alpha": "rad/s^2",
    "ydd": "m/s^2",
    "tan_phi": "1",
    "p": "Pa",
    "F_G": "N",
    "beta": "rad",
    "cycles": "1",
    "iterations_per_step": "1",
    "maxiter_steps": "1",
    "bracketed_steps": "1",
    "bore_margin": "m",
    "locked_share": "1",  # share of evaluation cycles with every pendulum locked (kernels/lock.py)
    "locked_end": "1",
    "locked": "1",  # a cycle of pistonnes run's cycles.parquet: every pendulum locked (kernels/lock.py)
    "cycle": "1",  # engine cycle from 0 (cycles.parquet)
    "window": "1",  # the cycle is in the evaluation window (cycles.parquet)
    "capture_probability": "1",  # share of replicates locked at the window's end
    "replicates": "1",
    "replicate": "1",
    "start_e_t": "m",  # a replicate's start (pistonnes.solver.starts)
    "start_e_b": "m",
    "start_gamma": "rad",
    **{name: unit for name, unit in HISTORY},
}
# n pendulums' numbered columns (gamma_peak_2 ..., gamma_2 ... in histories; layout.Model)
_MOST = pendulums(MAX_ABSORBERS)
for _name, _unit in (*METRICS, *_MOST.metrics):
    UNITS[_name] = _unit
    UNITS[_name + "_std"] = _unit
    UNITS[_name + "_se"] = _unit
    UNITS[_name + "_sd_starts"] = _unit
UNITS.update({_name: _unit for _name, _unit in _MOST.history})
for _name in criteria():  # the improvements over the baseline (pistonnes.model.metrics)
    UNITS["dV_" + _name] = "%"
    UNITS["dV_" + _name + "_se"] = "%"
    UNITS["dV_" + _name + "_significant"] = "1"


def unit_of(column: str, extra: dict[str, str] | None = None) -> str:
    if extra and column in extra:
        return extra[column]
    if column.startswith("base_"):
        return unit_of(column[5:], extra)
    return UNITS.get(column, "")


def to_arrow(df: pd.DataFrame, metadata: dict | None = None, units: dict[str, str] | None = None) -> pa.Table:
    """Arrow table of a DataFrame: NaN -> null, units in field and schema metadata."""
    arrays, fields, unit_map = [], [], {}
    for name in df.columns:
        col = df[name]
        if pd.api.types.is_float_dtype(col.dtype):
            values = col.to_numpy(dtype=np.float64)
            arr = pa.array(values, mask=~np.isfinite(values), type=pa.float64())
        elif isinstance(col.dtype, pd.CategoricalDtype):
            arr = pa.array(col.astype(str).to_numpy(dtype=object), type=pa.string())
        elif pd.api.types.is_string_dtype(col.dtype) and (
            col.dtype != object or pd.api.types.infer_dtype(col, skipna=True) == "string"
        ):
            # one Arrow type for text whatever pandas holds it as (object, or the str
            # dtype of a table read back from Parquet), so that every file of a dataset
            # has the same schema
            arr = pa.array(col.astype(object).to_numpy(), type=pa.string(), from_pandas=True)
        else:
            arr = pa.Array.from_pandas(col)
        unit = unit_of(name, units)
        unit_map[name] = unit
        fields.append(pa.field(name, arr.type, metadata={"unit": unit} if unit else None))
        arrays.append(arr)
    meta = {"pistonnes.units": json.dumps(unit_map)}
    for key, value in (metadata or {}).items():
        meta[f"pistonnes.{key}"] = value if isinstance(value, str) else json.dumps(value)
    booleans = [f.name for f in fields if pa.types.is_boolean(f.type)]
    if booleans:
        meta["pandas"] = json.dumps(_pandas_booleans(booleans))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))


def _pandas_booleans(names: list[str]) -> dict:
    """pandas' Parquet metadata naming ``names`` as nullable ``boolean`` columns; the
    other columns, not listed, convert by their Arrow type, and the index is a range."""
    columns = [
        {"name": n, "field_name": n, "pandas_type": "bool", "numpy_type": "boolean", "metadata": None} for n in names
    ]
    return {"index_columns": [], "column_indexes": [], "columns": columns, "pandas_version": pd.__version__}


def write_atomic(table: pa.Table, path: str | Path) -> None:
    """Write ``table`` to ``path`` through a temporary file in the same folder."""
    with replacing(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def write_frame(
    df: pd.DataFrame, path: str | Path, metadata: dict | None = None, units: dict[str, str] | None = None
) -> None:
    write_atomic(to_arrow(df, metadata, units), path)


def read_metadata(path: str | Path) -> dict:
    """The ``pistonnes.*`` schema metadata of a Parquet file, JSON-decoded where it is JSON."""
    raw = pq.read_schema(path).metadata or {}
    out = {}
    for k, v in raw.items():
        k = k.decode()
        if k.startswith("pistonnes."):
            try:
                out[k[len("pistonnes.") :]] = json.loads(v)
            except json.JSONDecodeError:
                out[k[len("pistonnes.") :]] = v.decode()
    return out
