"""From the kernels' raw cycle statistics to named metric columns and improvements.

Host-side numpy/pandas, no Warp, no files. Units: see layout.METRICS.

- ``<metric>`` is the mean over the evaluation cycles and ``<metric>_std`` the sample
  standard deviation (ddof = 1; null with a single cycle).
- ``status``: ``diverged`` (the kernel stopped the design), else ``not_converged`` (a
  step hit max_iter), else ``outside_bore`` (the pendulum left the bore), else ``ok``.
  A diverged design has null metrics. Metrics that do not apply (pendulum angles and
  bore margin of a 2-DOF piston) are null.
- Improvement, seed eq. 10: dV = 100 (V_2dof - V_3dof) / V_2dof [%], positive = better,
  with its standard error by first-order propagation of the two means' standard errors
  (std / sqrt(cycles), cycles treated as independent samples), and ``significant`` when
  dV != 0 and |dV| >= 2 se. Null wherever either side is not ``ok`` or V_2dof = 0.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .layout import (
    FLAG_DIVERGED,
    METRIC_NAMES,
    N_METRICS,
    S_BORE_MIN,
    S_BRACKETED,
    S_CYCLES,
    S_EVALS,
    S_MAXITER_STEPS,
    S_STEPS,
)

STATUSES = ("ok", "diverged", "not_converged", "outside_bore")
IMPROVED = ("severity_top", "severity_bottom", "impacts_top", "impacts_bottom", "energy")
PENDULUM_ONLY = ("gamma_peak", "rel_angle_peak")


def metric_columns(stats: np.ndarray, flags: np.ndarray, with_absorber: bool) -> pd.DataFrame:
    """One row per design: metric means and stds, bore margin, counters, status."""
    stats = np.asarray(stats, dtype=np.float64)
    n = stats[:, S_CYCLES]
    diverged = np.asarray(flags) == FLAG_DIVERGED
    cols: dict[str, np.ndarray] = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for m, name in enumerate(METRIC_NAMES):
            mean = stats[:, 2 * m].copy()
            std = np.sqrt(stats[:, 2 * m + 1] / (n - 1))
            std[n < 2] = np.nan
            mean[n < 1] = np.nan
            if not with_absorber and name in PENDULUM_ONLY:
                mean[:] = np.nan
                std[:] = np.nan
            cols[name] = mean
            cols[name + "_std"] = std
        bore = stats[:, S_BORE_MIN].copy()
        if not with_absorber:
            bore[:] = np.nan
        bore[n < 1] = np.nan
        cols["bore_margin"] = bore
        steps = stats[:, S_STEPS]
        cols["cycles"] = n.astype(np.int64)
        cols["iterations_per_step"] = np.where(steps > 0, stats[:, S_EVALS] / steps, np.nan)
        cols["maxiter_steps"] = stats[:, S_MAXITER_STEPS].astype(np.int64)
        cols["bracketed_steps"] = stats[:, S_BRACKETED].astype(np.int64)
    status = np.full(len(stats), "ok", dtype=object)
    status[bore < 0] = "outside_bore"
    status[stats[:, S_MAXITER_STEPS] > 0] = "not_converged"
    status[diverged] = "diverged"
    for name in METRIC_NAMES:
        cols[name][diverged] = np.nan
        cols[name + "_std"][diverged] = np.nan
    cols["bore_margin"][diverged] = np.nan
    df = pd.DataFrame(cols)
    df["status"] = pd.Categorical(status, categories=STATUSES)
    assert len(METRIC_NAMES) == N_METRICS
    return df


def improvement_columns(design: pd.DataFrame, base: pd.DataFrame) -> pd.DataFrame:
    """dV_<metric> [%], dV_<metric>_se [%], dV_<metric>_significant, row by row.

    ``base`` holds each design's baseline row, aligned with ``design``.
    """
    ok = (design["status"].astype(str).to_numpy() == "ok") & (base["status"].astype(str).to_numpy() == "ok")
    out = {}
    for name in IMPROVED:
        v3 = design[name].to_numpy(dtype=np.float64)
        v2 = base[name].to_numpy(dtype=np.float64)
        se3 = design[name + "_std"].to_numpy(dtype=np.float64) / np.sqrt(design["cycles"].to_numpy(dtype=np.float64))
        se2 = base[name + "_std"].to_numpy(dtype=np.float64) / np.sqrt(base["cycles"].to_numpy(dtype=np.float64))
        with np.errstate(invalid="ignore", divide="ignore"):
            dv = 100.0 * (v2 - v3) / v2
            se = 100.0 * np.sqrt((se3 / v2) ** 2 + (v3 * se2 / v2**2) ** 2)
        valid = ok & np.isfinite(dv) & (v2 != 0)
        dv = np.where(valid, dv, np.nan)
        se = np.where(valid, se, np.nan)
        significant = pd.array(
            np.where(valid & np.isfinite(se), (np.abs(dv) >= 2.0 * se) & (dv != 0), False), dtype="boolean"
        )
        significant[~(valid & np.isfinite(se))] = pd.NA
        out["dV_" + name] = dv
        out["dV_" + name + "_se"] = se
        out["dV_" + name + "_significant"] = significant
    return pd.DataFrame(out, index=design.index)
