"""Robust objectives: one metric of a design reduced over its scenarios, with standard
errors. Host-side numpy, no Warp, no files.

An objective is written ``reduction:metric`` (``worst:dV_severity_top``,
``cvar0.2:dV_energy``, ``mean:severity_top``, ``p_significant:dV_severity_top``):

- ``mean``: the mean over the scenarios;
- ``worst``: the worst scenario (the lowest improvement ``dV_*``, the highest raw metric);
- ``cvar<level>``: conditional value at risk, the mean of the worst ``ceil(level S)`` of
  the S scenarios (level in (0, 1]; ``cvar1`` is the mean);
- ``p_significant`` (``dV_*`` only): the share of scenarios where the design is
  significantly better (ΔV > 0 and the dataset's ``dV_*_significant``: |ΔV| ≥ 2 se for one
  start, Student's t_factor(k - 1) se for k replicates, pistonnes.analysis.estimates).

Improvements (``dV_*``, p_significant) are maximised, raw metrics (severity, impacts,
energy: lower is better) minimised (``Objective.sense``); which there are is the metrics
table's (pistonnes.model.metrics: METRICS).

**Failed designs.** A design that is not ``ok`` (diverged, not converged, outside the bore,
unsettled) in some scenario has no value there. ``mean``, ``worst`` and ``cvar`` of such a
design are undefined: it is *infeasible* (no value; an optimiser ranks it below every
feasible design), since a design that fails at one operating point is not robust, and a
missing value is never an improvement. ``p_significant`` counts such a scenario as not
significantly better and stays defined. A scenario whose 2-DOF *baseline* is not ok says
nothing about any design: it is left out of every design's reduction (``valid``), and the
caller reports how many were.

**Standard errors.** Values come with their standard errors over the evaluation cycles
(the ``_se`` columns, which account for the correlation between cycles). Scenarios are
``L`` listed combinations (fixed: speeds, say) times ``N`` random samples of uncertain
parameters (N = 1 without). Two standard errors are given:

- ``se_noise``: the cycles' noise alone, the scenario set held fixed. It is the error of
  the objective *of these scenarios* and what two evaluations of a design on the same
  scenarios must agree within (the calibration test uses it). Mean: first-order
  propagation, sqrt(Σ se²)/S; the others: a parametric bootstrap (each value redrawn as
  value + se z, z standard normal, the reduction recomputed).
- ``se``: where scenarios are random samples, the error of the objective as an estimate
  over the population of scenarios: the noise and the sampling variance together. Mean:
  the spread over the samples of the per-sample mean over the listed scenarios, s/√N,
  not below se_noise (that spread holds the noise too); the others: the bootstrap with
  the N samples also resampled with replacement. Without random samples, se = se_noise.
  The bootstrap of a minimum over resampled scenarios is rough (extremes are
  what a bootstrap estimates worst): for random scenarios prefer ``cvar``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from pistonnes.errors import ConfigError
from pistonnes.model.metrics import criteria, piston_metrics

REDUCTIONS = ("mean", "worst", "cvar", "p_significant")
# from the metrics table (pistonnes.model.metrics): the improvements of its criteria, which
# are maximised, and the piston's metrics where lower is better, minimised, criteria first
IMPROVEMENTS = tuple(f"dV_{m}" for m in criteria())
RAW_METRICS = (*criteria(), *(m.name for m in piston_metrics() if m.lower_is_better and not m.improved))
METRICS = (*IMPROVEMENTS, *RAW_METRICS)
BOOTSTRAP_DRAWS = 400
_CVAR = re.compile(r"^cvar(\d*\.?\d+)$")


@dataclass(frozen=True)
class Objective:
    """``reduction`` of ``metric`` over a design's scenarios (``level`` for cvar)."""

    reduction: str
    metric: str
    level: float | None = None

    @property
    def name(self) -> str:
        head = f"cvar{self.level:g}" if self.reduction == "cvar" else self.reduction
        return f"{head}:{self.metric}"

    @property
    def sense(self) -> str:
        """'max' (improvements, p_significant) or 'min' (raw metrics)."""
        return "max" if self.metric.startswith("dV_") or self.reduction == "p_significant" else "min"

    @property
    def unit(self) -> str:
        if self.reduction == "p_significant":
            return "1"
        from pistonnes.io.parquet import unit_of

        return unit_of(self.metric)

    @classmethod
    def parse(cls, text, key: str = "optimize.objectives") -> Objective:
        where = f"[{key.split('.')[0]}] {key.split('.', 1)[1]}" if "." in key else key
        if not isinstance(text, str) or text.count(":") != 1:
            raise ConfigError(f"{where} = {text!r}: expected 'reduction:metric', e.g. 'worst:dV_severity_top'", key=key)
        head, metric = text.split(":")
        level = None
        if _CVAR.match(head):
            level = float(_CVAR.match(head).group(1))
            if not 0 < level <= 1:
                raise ConfigError(f"{where} = {text!r}: cvar level {level:g}: expected a number in (0, 1]", key=key)
            head = "cvar"
        if head not in REDUCTIONS:
            raise ConfigError(
                f"{where} = {text!r}: reduction {head!r}: expected mean, worst, cvar<level> (e.g. cvar0.2) or p_significant",
                key=key,
            )
        if metric not in METRICS:
            raise ConfigError(f"{where} = {text!r}: metric {metric!r}: expected one of {', '.join(METRICS)}", key=key)
        if head == "p_significant" and not metric.startswith("dV_"):
            raise ConfigError(
                f"{where} = {text!r}: p_significant needs an improvement; expected a dV_ metric (e.g. dV_severity_top)",
                key=key,
            )
        return cls(head, metric, level)


@dataclass(frozen=True)
class Reduced:
    """Per design: the objective's value, its standard errors (module doc), whether it is
    feasible, and the share of its (valid) scenarios where it was not ok."""

    value: np.ndarray
    se: np.ndarray
    se_noise: np.ndarray
    feasible: np.ndarray
    failed_share: np.ndarray


def _reduce(obj: Objective, v: np.ndarray, se: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The reduction over the last two axes (L, N) of v [..., L, N] of feasible designs,
    over the scenarios ``valid`` [L, N] marks (masked explicitly: no value is ever
    replaced by a number); se for p_significant's test."""
    shape = (*v.shape[:-2], -1)
    mask = np.broadcast_to(valid, v.shape).reshape(shape)
    n = int(valid.sum())
    if obj.reduction == "p_significant":
        better = (v > 0) & (v >= 2.0 * se)  # NaN (failed) compares False: not better
        return (better.reshape(shape) & mask).sum(axis=-1) / max(n, 1)
    sign = 1.0 if obj.sense == "max" else -1.0
    x = sign * v.reshape(shape)
    if obj.reduction == "mean":
        out = np.where(mask, x, 0.0).sum(axis=-1) / n
    elif obj.reduction == "worst":
        out = np.where(mask, x, np.inf).min(axis=-1)
    else:
        k = max(int(np.ceil(obj.level * n - 1e-9)), 1)
        ordered = np.sort(np.where(mask, x, np.inf), axis=-1)  # left-out scenarios last
        out = ordered[..., :k].sum(axis=-1) / k
    return sign * out


def _shrunk(v: np.ndarray, s: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The bootstrap's stand-in for each design's true scenario values [D, L, N]: the
    estimates shrunk toward the design's mean over its scenarios by the share of their
    spread that is not noise, 1 - mean(se²)/var (at least 0). Redrawing noise around the
    raw estimates would count the noise twice in their spread and overstate the error of
    a minimum over close scenarios (by about 20 % in tests/test_robust.py)."""
    flat = v.reshape(len(v), -1)
    # the scenarios kept that have a value (p_significant's designs may miss some: those
    # stay without one, never better)
    mask = np.broadcast_to(valid, v.shape).reshape(len(v), -1) & np.isfinite(flat)
    n = np.maximum(mask.sum(axis=1), 1)
    m = np.where(mask, flat, 0.0).sum(axis=1) / n
    dev = np.where(mask, flat - m[:, None], 0.0)
    var = np.where(n > 1, (dev**2).sum(axis=1) / np.maximum(n - 1, 1), 0.0)
    noise = np.where(mask, s.reshape(len(v), -1) ** 2, 0.0).sum(axis=1) / n
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.clip(np.where(var > 0, 1.0 - noise / var, 0.0), 0.0, 1.0)
    return m[:, None, None] + c[:, None, None] * (v - m[:, None, None])


def reduce_scenarios(
    obj: Objective,
    values: np.ndarray,
    ses: np.ndarray,
    ok: np.ndarray,
    valid: np.ndarray | None = None,
    random: bool = False,
    draws: int = BOOTSTRAP_DRAWS,
    seed: int = 0,
) -> Reduced:
    """``obj`` of each design: values, ses, ok [D, L, N] (designs, listed scenarios,
    random samples); ``valid`` [L, N] the scenarios whose baseline is ok (default all);
    ``random``: the N samples are random draws (the se then holds their sampling
    variance). Bootstrap draws come from ``seed``, so the errors are reproducible."""
    values = np.asarray(values, dtype=float)
    ses = np.asarray(ses, dtype=float)
    ok = np.asarray(ok, dtype=bool) & np.isfinite(values)
    D, L, N = values.shape
    valid = np.ones((L, N), dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    n_valid = int(valid.sum())
    failed = (~ok & valid).reshape(D, -1).sum(axis=1) / max(n_valid, 1)
    if obj.reduction == "p_significant":
        feasible = np.full(D, n_valid > 0)
    else:
        feasible = (failed == 0) & (n_valid > 0)
    v = np.where(ok, values, np.nan)
    s = np.where(ok & np.isfinite(ses), ses, 0.0)  # a failed entry's error is never used
    value = np.full(D, np.nan)
    se_noise = np.full(D, np.nan)
    se_total = np.full(D, np.nan)
    if not feasible.any():
        return Reduced(value, se_total, se_noise, feasible, failed)
    f = feasible
    value[f] = _reduce(obj, v[f], s[f], valid)
    rng = np.random.default_rng(seed)
    random = random and N > 1
    if obj.reduction == "mean":
        sv = np.where(valid, s[f], 0.0)
        per_l = valid.sum(axis=0)  # listed scenarios valid in each sample
        se_noise[f] = np.sqrt((sv**2).sum(axis=(1, 2))) / n_valid
        if random:
            cols = per_l > 0
            w = np.where(valid, v[f], 0.0).sum(axis=1)[:, cols] / per_l[cols]
            spread = w.std(axis=1, ddof=1) / math.sqrt(cols.sum())
            se_total[f] = np.maximum(spread, se_noise[f])
        else:
            se_total[f] = se_noise[f]
    else:
        z = rng.standard_normal((draws, *v[f].shape))
        noisy = _shrunk(v[f], s[f], valid)[None] + s[f][None] * z
        se_noise[f] = _reduce(obj, noisy, s[f][None], valid).std(axis=0, ddof=1)
        if random:
            reduced = []
            for b in range(draws):
                pick = rng.integers(0, N, size=N)
                reduced.append(_reduce(obj, noisy[b][:, :, pick], s[f][:, :, pick], valid[:, pick]))
            se_total[f] = np.std(reduced, axis=0, ddof=1)
        else:
            se_total[f] = se_noise[f]
    return Reduced(value, se_total, se_noise, feasible, failed)


@dataclass(frozen=True)
class Difference:
    """The objective of design 0 minus that of design 1, on the same scenarios, with its
    standard errors (as Reduced's, of the difference); NaN where either is infeasible."""

    value: float
    se: float
    se_noise: float
    feasible: bool


def reduce_difference(
    obj: Objective,
    values: np.ndarray,
    ses: np.ndarray,
    ok: np.ndarray,
    valid: np.ndarray | None = None,
    random: bool = False,
    draws: int = BOOTSTRAP_DRAWS,
    seed: int = 0,
) -> Difference:
    """``obj`` of design 0 minus ``obj`` of design 1 (values, ses, ok [2, L, N]: two
    designs evaluated on the same scenarios, their cycles' noise independent).

    The scenarios are shared, so their sampling variance is that of the *paired*
    difference. ``se_noise``: the cycles' noise alone, by first-order propagation
    (mean) or the parametric bootstrap of reduce_scenarios with both designs' noise
    redrawn independently. ``se``, with random samples: for the mean, the spread over
    the samples of the difference of the per-sample means, s/√N; for the others, the
    jackknife over the samples (each left out in turn, both designs' objectives
    recomputed): resampling pistons with replacement overstated the error of a paired
    CVaR difference by about a third (tests/test_robust.py), the jackknife did not; not
    below se_noise either way. For ``worst`` the jackknife of a minimum is rough. Where
    the two designs' improvements share one baseline run their noise is positively
    correlated through it, which this leaves out: the error is then a little too
    large, not too small."""
    values = np.asarray(values, dtype=float)
    ses = np.asarray(ses, dtype=float)
    if values.shape[0] != 2:
        raise ValueError(f"reduce_difference takes two designs, got {values.shape[0]}")
    both = reduce_scenarios(obj, values, ses, ok, valid, random, draws, seed)
    if not both.feasible.all():
        return Difference(math.nan, math.nan, math.nan, False)
    ok = np.asarray(ok, dtype=bool) & np.isfinite(values)
    _, L, N = values.shape
    valid = np.ones((L, N), dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    v = np.where(ok, values, np.nan)
    s = np.where(ok & np.isfinite(ses), ses, 0.0)
    value = float(both.value[0] - both.value[1])
    random = random and N > 1
    rng = np.random.default_rng(seed)
    if obj.reduction == "mean":
        se_noise = float(np.hypot(*both.se_noise))
        se = se_noise
        if random:
            per_l = valid.sum(axis=0)
            cols = per_l > 0
            w = np.where(valid, v, 0.0).sum(axis=1)[:, cols] / per_l[cols]
            se = max(float((w[0] - w[1]).std(ddof=1) / math.sqrt(cols.sum())), se_noise)
        return Difference(value, se, se_noise, True)
    z = rng.standard_normal((draws, *v.shape))
    noisy = _shrunk(v, s, valid)[None] + s[None] * z
    reduced = _reduce(obj, noisy, s[None], valid)  # [draws, 2]
    se_noise = float((reduced[:, 0] - reduced[:, 1]).std(ddof=1))
    se = se_noise
    if random:
        left_out = []
        for i in range(N):
            keep = np.arange(N) != i
            if not valid[:, keep].any():
                continue
            r = _reduce(obj, v[:, :, keep], s[:, :, keep], valid[:, keep])
            left_out.append(r[0] - r[1])
        d = np.asarray(left_out)
        jackknife = math.sqrt((len(d) - 1) / len(d) * float(((d - d.mean()) ** 2).sum()))
        se = max(jackknife, se_noise)
    return Difference(value, se, se_noise, True)
