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
- ``locked_share``: the share of the window's cycles in which every pendulum was locked
  into a periodic orbit (NES capture, kernels/lock.py), and ``locked_end`` whether the
  window's last cycle was; null for a 2-DOF piston and a diverged design.
- ``status``: ``diverged`` (the kernel stopped the design), else ``not_converged`` (a
  step hit max_iter), else ``outside_bore`` (the pendulum left the bore), else
  ``unsettled`` (not stationary within max_warmup_cycles), else ``ok``. A diverged
  design has null metrics. Metrics that do not apply (pendulum angles and bore margin of
  a 2-DOF piston) are null.
- Improvement, seed eq. 10: dV = 100 (V_2dof - V_3dof) / V_2dof [%], positive = better,
  for each metric of IMPROVED (the criteria of the metrics table, pistonnes.model.metrics),
  with its standard error by first-order propagation of the two means' standard errors,
  and ``significant`` when dV != 0 and |dV| >= 2 se (with k >= 2 replicates,
  t_factor(k - 1) se: replicate_improvements). Null wherever either side is not ``ok``
  (an unsettled design included) or V_2dof = 0.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from pistonnes.model.layout import (
    FLAG_DIVERGED,
    MEAN,
    PISTON_METRICS,
    S_BORE_MIN,
    S_BRACKETED,
    S_CYCLES,
    S_EVALS,
    S_LOCKED,
    S_LOCKED_END,
    S_MAXITER_STEPS,
    S_STATIONARY,
    S_STEPS,
    S_WARMUP,
    SE,
    STD,
    Model,
)
from pistonnes.model.metrics import criteria, owned_by

STATUSES = ("ok", "unsettled", "diverged", "not_converged", "outside_bore")
IMPROVED = criteria()  # the metrics table's criteria: dV_<metric> is computed for these
PENDULUM_ONLY = tuple(m.name for m in owned_by("pendulum"))  # the one-pendulum model's absorber metrics


def metric_columns(stats: np.ndarray, flags: np.ndarray, model: Model) -> pd.DataFrame:
    """One row per design of ``model`` (layout.Model: BASELINE, ONE_PENDULUM,
    pendulums(n)): metric means, stds and standard errors, bore margin, stationarity and
    warm-up, counters, status."""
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
    with np.errstate(invalid="ignore", divide="ignore"):
        share = stats[:, S_LOCKED] / n
    share[(n < 1) | diverged | baseline] = np.nan
    cols["locked_share"] = share
    locked_end = pd.array(stats[:, S_LOCKED_END] == 1.0, dtype="boolean")
    locked_end[(n < 1) | diverged | baseline] = pd.NA
    cols["locked_end"] = locked_end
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
        out["dV_" + name] = dv
        out["dV_" + name + "_se"] = se
        out["dV_" + name + "_significant"] = _significant(dv, se, valid)
    return pd.DataFrame(out, index=design.index, copy=False)  # fresh arrays


# a design's status over its replicates: the first of these that any replicate has
STATUS_PRIORITY = ("diverged", "not_converged", "outside_bore", "unsettled", "ok")


def _groups(values, k: int) -> np.ndarray:
    """[n k] row values -> [n, k] float64, replicate r of row i at [i, r]."""
    return np.asarray(values, dtype=np.float64).reshape(-1, k)


def _starts_se(spread: np.ndarray, k: int) -> np.ndarray:
    """Standard error of the mean over k >= 2 replicates [n] from the spread s_b (ddof 1)
    between the replicates' means [n]: s_b / sqrt(k). The replicates
    are independent (other starts, other trajectories), so s_b^2 estimates the variance
    of one replicate's mean whatever its cycles' correlation and whatever the starts add
    (a locking and a non-locking start), with k - 1 degrees of freedom: the error of the
    mean is then a Student t with k - 1 of them. Against 8 other starts of 40 cycles after
    200 warm-up cycles this gave rms z 1.05 over the calibration designs, against 0.95
    for max(s_b^2, the within-window errors' mean square) and 2.28 for the within-window
    errors alone (docs/convergence.md, 'Replicates')."""
    return spread / np.sqrt(k)


def t_factor(dof: int) -> float:
    """The Student t quantile, for ``dof`` degrees of freedom, of the normal's 2 sigma
    (two-sided 4.55 %): the multiple of a standard error beyond which a mean of k = dof + 1
    replicates differs significantly from zero as often by chance as a known-variance
    mean beyond 2 se. Exact for 1 and 2 degrees of freedom, else Cornish-Fisher's
    expansion to fourth order (within 0.3 % from 3 degrees of freedom on); 2 for dof = 0
    (one run: its standard error is the within-window one, with many degrees of freedom)."""
    p = 0.5 + 0.5 * math.erf(2.0 / math.sqrt(2.0))  # 0.97725
    if dof <= 0:
        return 2.0
    if dof == 1:
        return math.tan(math.pi * (p - 0.5))
    if dof == 2:
        return (2.0 * p - 1.0) / math.sqrt(2.0 * p * (1.0 - p))
    z, v = 2.0, float(dof)
    return (
        z
        + (z**3 + z) / (4 * v)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * v**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * v**3)
        + (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / (92160 * v**4)
    )


def replicate_summary(rows: pd.DataFrame, k: int, model: Model) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A design's columns from its k replicates' metric_columns rows (replicate r of
    design i at row i k + r; k >= 2): (per design, the same columns as metric_columns plus
    ``<metric>_sd_starts``, ``capture_probability`` and ``replicates``; per replicate,
    the rows as they came with ``replicate``).

    - ``<metric>``: the mean over the replicates' window means; ``<metric>_sd_starts`` the
      spread between them (ddof 1) and ``<metric>_se`` = sd_starts / sqrt(k) (_starts_se);
      ``<metric>_std`` the cycle-to-cycle spread pooled over the replicates;
    - ``locked_share``: the share of all replicates' evaluation cycles that were locked;
      ``capture_probability``: the share of replicates locked at the window's end;
    - ``status``: the first of STATUS_PRIORITY that any replicate has (a design with one
      diverged or unsettled start is flagged, never averaged as if it were ok);
      ``stationary`` only where every replicate was; ``bore_margin`` the smallest;
      ``warmup_used`` the most; ``cycles``, ``maxiter_steps``, ``bracketed_steps`` summed.
    """
    n = len(rows) // k
    out: dict[str, object] = {}
    for name in model.metric_names:
        means = _groups(rows[name], k)
        with np.errstate(invalid="ignore"):
            out[name] = means.mean(axis=1)
            out[name + "_std"] = np.sqrt(np.mean(_groups(rows[name + "_std"], k) ** 2, axis=1))
            spread = np.std(means, axis=1, ddof=1)
            out[name + "_se"] = _starts_se(spread, k)
            out[name + "_sd_starts"] = spread
    out["bore_margin"] = _groups(rows["bore_margin"], k).min(axis=1)
    stationary = rows["stationary"].to_numpy(dtype=np.float64, na_value=np.nan).reshape(n, k)
    verdict = pd.array(np.all(stationary == 1.0, axis=1), dtype="boolean")
    verdict[np.isnan(stationary).any(axis=1)] = pd.NA
    out["stationary"] = verdict
    out["warmup_used"] = rows["warmup_used"].to_numpy().reshape(n, k).max(axis=1)
    out["cycles"] = rows["cycles"].to_numpy().reshape(n, k).sum(axis=1)
    out["iterations_per_step"] = _groups(rows["iterations_per_step"], k).mean(axis=1)
    share = _groups(rows["locked_share"], k)
    out["locked_share"] = share.mean(axis=1)
    end = rows["locked_end"].to_numpy(dtype=np.float64, na_value=np.nan).reshape(n, k)
    out["locked_end"] = pd.array(np.all(end == 1.0, axis=1), dtype="boolean")
    out["locked_end"][np.isnan(end).any(axis=1)] = pd.NA
    out["capture_probability"] = end.mean(axis=1)
    out["maxiter_steps"] = rows["maxiter_steps"].to_numpy().reshape(n, k).sum(axis=1)
    out["bracketed_steps"] = rows["bracketed_steps"].to_numpy().reshape(n, k).sum(axis=1)
    codes = rows["status"].cat.codes.to_numpy().reshape(n, k)
    rank = np.array([STATUS_PRIORITY.index(s) for s in rows["status"].cat.categories])
    worst = np.take(rank, codes).min(axis=1)
    status = np.array([STATUSES.index(STATUS_PRIORITY[r]) for r in range(len(STATUS_PRIORITY))])[worst]
    out["status"] = pd.Categorical.from_codes(status.astype(np.int8), categories=STATUSES)
    out["replicates"] = np.full(n, k, dtype=np.int64)
    per_design = pd.DataFrame(out, copy=False)
    per_replicate = rows.copy()
    per_replicate.insert(0, "replicate", np.tile(np.arange(k, dtype=np.int64), n))
    return per_design, per_replicate


def replicate_improvements(
    design: pd.DataFrame, base: pd.DataFrame, design_rows: pd.DataFrame, base_rows: pd.DataFrame, k: int
) -> pd.DataFrame:
    """improvement_columns for designs of k >= 2 replicates, paired by replicate.

    ``design``/``base``: replicate_summary's rows of the designs and of each design's
    baseline (aligned); ``design_rows``/``base_rows``: their replicates (row i k + r,
    replicate r of design i and of its baseline, which share start r). With the means
    V_3 and V_2 over the replicates, dV = 100 (V_2 - V_3) / V_2 and, to first order,
    se = 100 s_d / (|V_2| sqrt(k)) with s_d the spread (ddof 1) of the paired
    d_r = V_3r - R V_2r, R = V_3 / V_2 (the spread of each replicate's own
    100 (V_2r - V_3r) / V_2 about dV): a design and its baseline that move together from
    start to start cancel that part. ``significant`` where |dV| >= t_factor(k - 1) se.
    Null where either status is not ok, as improvement_columns."""
    ok = (design["status"] == "ok").to_numpy(dtype=bool, na_value=False) & (base["status"] == "ok").to_numpy(
        dtype=bool, na_value=False
    )
    out = {}
    for name in IMPROVED:
        v3r, v2r = _groups(design_rows[name], k), _groups(base_rows[name], k)
        with np.errstate(invalid="ignore", divide="ignore"):
            v3, v2 = v3r.mean(axis=1), v2r.mean(axis=1)
            d = v3r - (v3 / v2)[:, None] * v2r
            dv = 100.0 * (v2 - v3) / v2
            se = 100.0 * np.std(d, axis=1, ddof=1) / (np.abs(v2) * np.sqrt(k))
        valid = ok & np.isfinite(dv) & (v2 != 0)
        out["dV_" + name] = np.where(valid, dv, np.nan)
        out["dV_" + name + "_se"] = np.where(valid, se, np.nan)
        out["dV_" + name + "_significant"] = _significant(
            out["dV_" + name], out["dV_" + name + "_se"], valid, t_factor(k - 1)
        )
    return pd.DataFrame(out, index=design.index, copy=False)


def _significant(dv: np.ndarray, se: np.ndarray, valid: np.ndarray, factor: float = 2.0):
    """|dV| >= factor se and dV != 0, null where dV or its se is not known."""
    known = valid & np.isfinite(se)
    significant = pd.array(np.where(known, (np.abs(dv) >= factor * se) & (dv != 0), False), dtype="boolean")
    significant[~known] = pd.NA
    return significant
