"""Measured pressure and crank-speed traces: CSV or Parquet, long format.

One file holds one or more traces, one per mean engine speed, with the columns
``speed_rpm`` (the trace's mean speed), ``theta_deg`` (crank angle, increasing over one
720 deg cycle) and the value column: ``p`` (pressure, in ``trace_unit`` bar or Pa) or
``omega`` (crank speed, in ``trace_unit`` rpm or rad/s). Values are converted to SI
here and checked for plausibility, so that a wrong declared unit is caught.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pistonnes.config import Config
from pistonnes.errors import ConfigError

PRESSURE_UNITS = {"bar": 1.0e5, "Pa": 1.0}
SPEED_UNITS = {"rpm": 2.0 * np.pi / 60.0, "rad/s": 1.0}


def _read_table(path: Path, what: str) -> pd.DataFrame:
    if not path.exists():
        raise ConfigError(f"{what} = {str(path)!r}: file not found; expected a CSV or Parquet trace file", key=None)
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            return pd.read_parquet(path)
        return pd.read_csv(path)
    except Exception as exc:  # any reader failure is the file's fault, say so in one line
        first = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        raise ConfigError(
            f"{what} = {str(path)!r}: cannot be read as {'Parquet' if path.suffix.lower() in ('.parquet', '.pq') else 'CSV'}: {first}"
        ) from None


def read_traces(path: Path, value_column: str, scale: float, what: str) -> dict[float, tuple[np.ndarray, np.ndarray]]:
    """{speed_rpm: (theta_deg, value * scale)} from a long-format trace file."""
    df = _read_table(path, what)
    needed = ["speed_rpm", "theta_deg", value_column]
    missing = [c for c in needed if c not in df.columns]
    if missing:
        raise ConfigError(
            f"{what} = {str(path)!r}: missing column(s) {', '.join(missing)}; expected columns {', '.join(needed)}"
        )
    if len(df) == 0:
        raise ConfigError(f"{what} = {str(path)!r}: the file has no rows; expected one 720 deg cycle per mean speed")
    for c in needed:
        values = pd.to_numeric(df[c], errors="coerce")
        bad = values.isna() | ~np.isfinite(values.to_numpy(dtype=float, na_value=np.nan))
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise ConfigError(
                f"{what} = {str(path)!r}: column {c} row {row + 1} is {df[c].iloc[row]!r}; expected a finite number"
            )
        df[c] = values.astype(float)
    out = {}
    for speed, group in df.groupby("speed_rpm", sort=True):
        theta = group["theta_deg"].to_numpy()
        values = group[value_column].to_numpy() * scale
        if len(theta) < 8:
            raise ConfigError(
                f"{what} = {str(path)!r}: the trace at {speed:g} rpm has {len(theta)} samples; expected at least 8 over 720 deg"
            )
        steps = np.diff(theta)
        if np.any(steps <= 0):
            j = int(np.flatnonzero(steps <= 0)[0])
            raise ConfigError(
                f"{what} = {str(path)!r}: theta_deg at {speed:g} rpm is not increasing ({theta[j]:g} then {theta[j + 1]:g} deg); "
                "expected samples in increasing crank angle"
            )
        span = theta[-1] - theta[0]
        if span > 720.0 + 1e-9 or span + steps.max() < 720.0 - 1e-9:
            raise ConfigError(
                f"{what} = {str(path)!r}: the trace at {speed:g} rpm covers {span:g} deg ({theta[0]:g} to {theta[-1]:g}); "
                "expected one full 720 deg cycle"
            )
        if speed <= 0:
            raise ConfigError(f"{what} = {str(path)!r}: speed_rpm = {speed:g}; expected mean speeds > 0")
        out[float(speed)] = (theta, values)
    return out


def _resolve(cfg: Config, name: str) -> Path:
    p = Path(name)
    return p if p.is_absolute() else Path(cfg.base_dir) / p


def load_pressure_traces(cfg: Config):
    """Pressure traces of the config [Pa], or None for the Wiebe model."""
    if cfg.pressure.model != "trace":
        return None
    what = "[pressure] trace"
    traces = read_traces(_resolve(cfg, cfg.pressure.trace), "p", PRESSURE_UNITS[cfg.pressure.trace_unit], what)
    for speed, (_, p) in traces.items():
        if not (1.0e3 <= p.min() and p.max() <= 5.0e7 and p.max() >= 2.0e5):
            unit = cfg.pressure.trace_unit
            raise ConfigError(
                f"{what}: at {speed:g} rpm p runs from {p.min() / PRESSURE_UNITS[unit]:g} to {p.max() / PRESSURE_UNITS[unit]:g} {unit}; "
                f"expected a fired cycle between 0.01 and 500 bar (is trace_unit = {unit!r} right?)",
                key="pressure.trace_unit",
            )
    return traces


def load_speed_traces(cfg: Config):
    """Crank-speed traces of the config [rad/s], or None unless the speed model is 'trace'."""
    if cfg.speed.model != "trace":
        return None
    what = "[speed] trace"
    traces = read_traces(_resolve(cfg, cfg.speed.trace), "omega", SPEED_UNITS[cfg.speed.trace_unit], what)
    for speed, (_, omega) in traces.items():
        mean = omega.mean() * 60.0 / (2.0 * np.pi)
        if not (0.7 * speed <= mean <= 1.3 * speed) or omega.min() <= 0:
            unit = cfg.speed.trace_unit
            raise ConfigError(
                f"{what}: the trace labelled {speed:g} rpm averages {mean:g} rpm once read as {unit}; "
                f"expected positive speeds within 30 % of the label (is trace_unit = {unit!r} right?)",
                key="speed.trace_unit",
            )
    return traces
