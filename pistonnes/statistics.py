"""From the kernels' cycle statistics to named metric columns and improvements.

Host-side numpy/pandas, no Warp, no files. Units: see layout.METRICS.

- The columns are the model's (layout.Model.metric_names): the piston's, and each
  absorber's (``gamma_peak``, ``rel_angle_peak`` for one pendulum; ``gamma_peak_1``,
  ``gamma_peak_2``, ... for several); ``bore_margin`` is the smallest over all of them.
- ``<metric>`` is the mean over the design's evaluation window (``cycles`` cycles after
  ``warmup_used`` warm-up cycles), ``<metric>_std`` the sample standard deviation of its
  cycles (ddof = 1; null with a single cycle) and ``<metric>_se`` the standard error of
  that mean, which accounts for the correlation between cycles (kernels/series.py).
- ``stationary``: whether the design's start-up transient had died out before its
  window (docs/convergence.md, "Warm-up until stationary"); null where the run could
  not check it (a single evaluation cycle, or max_warmup_cycles below warmup_cycles +
  eval_cycles: a fixed warm-up) and for a diverged design.
- ``status``: ``diverged`` (the kernel stopped the design), else ``not_converged`` (a
  step hit max_iter), else ``outside_bore`` (the pendulum left the bore), else
  ``unsettled`` (not stationary within max_warmup_cycles), else ``ok``. A diverged
  design has null metrics. Metrics that do not apply (pendulum angles and bore margin of
  a 2-DOF piston) are null.
- Improvement, seed eq. 10: dV = 100 (V_2dof - V_3dof) / V_2dof [%], positive = better,
  with its standard error by first-order propagation of the two means' standard errors,
  and ``significant`` when dV != 0 and |dV| >= 2 se. Null wherever either side is not
  ``ok`` (an unsettled design included) or V_2dof = 0.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .layout import (
    FLAG_DIVERGED,
    MEAN,
    PISTON_METRICS,
    S_BORE_MIN,
    S_BRACKETED,
    S_CYCLES,
    S_EVALS,
    S_MAXITER_STEPS,
    S_STATIONARY,
    S_STEPS,
    S_WARMUP,
    SE,
    STD,
    Model,
    as_model,
)

STATUSES = ("ok", "unsettled", "diverged", "not_converged", "outside_bore")
IMPROVED = ("severity_top", "severity_bottom", "impacts_top", "impacts_bottom", "energy")
PENDULUM_ONLY = ("gamma_peak", "rel_angle_peak")  # the one-pendulum model's absorber metrics


def metric_columns(stats: np.ndarray, flags: np.ndarray, model: Model | bool) -> pd.DataFrame:
    """One row per design of ``model`` (layout.Model, or the older with_absorber flag:
    False the 2-DOF baseline, True one pendulum): metric means, stds and standard
    errors, bore margin, stationarity and warm-up, counters, status."""
    model = as_model(model)
    stats = np.asarray(stats, dtype=np.float64)
    n = stats[:, S_CYCLES]
    diverged = np.asarray(flags) == FLAG_DIVERGED
    baseline = model.absorbers == 0
    piston = {m for m, _ in PISTON_METRICS}
    by_column = np.ascontiguousarray(stats.T)  # one pass over the rows; each column then contiguous
    cols: dict[str, np.ndarray] = {}
    for name in model.metric_names:
        for suffix, which in (("", MEAN), ("_std", STD), ("_se", SE)):
            values = by_column[model.stat_column(name, which)]  # a row of our own copy
            values[(n < (1 if which == MEAN else 2)) | diverged] = np.nan
            if baseline and name not in piston:
                values[:] = np.nan
            cols[name + suffix] = values
    bore = stats[:, S_BORE_MIN].copy()
    bore[(n < 1) | diverged | baseline] = np.nan
    cols["bore_margin"] = bore
    verdict = stats[:, S_STATIONARY]  # 1 stationary, 0 not within the budget, NaN not checked
    stationary = pd.array(verdict == 1.0, dtype="boolean")
    stationary[np.isnan(verdict) | diverged] = pd.NA
    cols["stationary"] = stationary
    cols["warmup_used"] = stats[:, S_WARMUP].astype(np.int64)
    steps = stats[:, S_STEPS]
    cols["cycles"] = n.astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        cols["iterations_per_step"] = np.where(steps > 0, stats[:, S_EVALS] / steps, np.nan)
    cols["maxiter_steps"] = stats[:, S_MAXITER_STEPS].astype(np.int64)
    cols["bracketed_steps"] = stats[:, S_BRACKETED].astype(np.int64)
    status = np.zeros(len(stats), dtype=np.int8)  # a code into STATUSES, the later rule winning
    status[verdict == 0.0] = STATUSES.index("unsettled")
    status[bore < 0] = STATUSES.index("outside_bore")
    status[stats[:, S_MAXITER_STEPS] > 0] = STATUSES.index("not_converged")
    status[diverged] = STATUSES.index("diverged")
    cols["status"] = pd.Categorical.from_codes(status, categories=STATUSES)
    return pd.DataFrame(cols, copy=False)  # arrays of our own: no copy, no stacking into blocks


def improvement_columns(design: pd.DataFrame, base: pd.DataFrame) -> pd.DataFrame:
    """dV_<metric> [%], dV_<metric>_se [%], dV_<metric>_significant, row by row.

    ``base`` holds each design's baseline row, aligned with ``design``.
    """

    def is_ok(status: pd.Series) -> np.ndarray:  # a status unknown is not ok
        return (status == "ok").to_numpy(dtype=bool, na_value=False)

    ok = is_ok(design["status"]) & is_ok(base["status"])
    out = {}
    for name in IMPROVED:
        v3 = design[name].to_numpy(dtype=np.float64)
        v2 = base[name].to_numpy(dtype=np.float64)
        se3 = design[name + "_se"].to_numpy(dtype=np.float64)
        se2 = base[name + "_se"].to_numpy(dtype=np.float64)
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
    return pd.DataFrame(out, index=design.index, copy=False)  # fresh arrays
