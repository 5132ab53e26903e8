"""The stationarity check and the window statistics of pistonnes/kernels/series.py, in
plain numpy, written from their docstrings to check the kernels (and used by the
stationarity study to put a later window beside the one a run reports). Imports nothing
from pistonnes.

series: [K, N_SERIES] one design's per-cycle values (layout.SERIES order). For a model of
n pendulums, whose series appends pendulums 2..n's peak angles (layout.Model.series),
``detect``, ``collapse`` and ``metrics`` name its columns: every pendulum's peak angles
are watched as the first pendulum's are.
"""

from __future__ import annotations

import numpy as np

# layout.SERIES order: severity_top, severity_bottom, impacts_top, impacts_bottom,
# contacts_top, contacts_bottom, energy, slap_ke, force_peak, gamma_peak, rel_angle_peak,
# excursion. Written here by hand, as the reference is; tests/test_metric_registry.py
# checks them against the metrics table (pistonnes/model/metrics.py).
DETECT = (0, 1, 6, 9, 10)
COLLAPSE = (9, 10)
COUNTS = (2, 3, 4, 5)
N_METRICS = 11
Z_CHECK, VARIANCE_RATIO, RELATIVE_FLOOR = 2.0, 10.0, 1.0e-6
RHO_MIN, RHO_MAX = -0.5, 0.9


def _segment(x: np.ndarray) -> tuple[float, float]:
    return float(x.mean()), float(x.var(ddof=1)) if len(x) > 1 else 0.0


def agree(check: np.ndarray, window: np.ndarray, detect=DETECT, collapse=COLLAPSE) -> bool:
    """Whether a check window [n, N_SERIES] and the window after it agree."""
    n = len(window)
    for m in detect:
        mc, vc = _segment(check[:, m].astype(np.float64))
        mw, vw = _segment(window[:, m].astype(np.float64))
        floor = max(abs(mc), abs(mw)) * RELATIVE_FLOOR
        if (mw - mc) ** 2 > Z_CHECK**2 * ((vc + vw) / n + floor**2):
            return False
        if m in collapse:
            hi, lo = np.sqrt(max(vc, vw)), np.sqrt(min(vc, vw))
            if hi > 1e-3 * max(abs(mc), abs(mw)) and lo * VARIANCE_RATIO < hi:
                return False
    return True


def settle(
    series: np.ndarray, warmup_cycles: int, eval_cycles: int, max_cycles: int, detect=DETECT, collapse=COLLAPSE
) -> tuple[int, float]:
    """(window's first cycle, stationary 1.0 / 0.0, or NaN where no check was possible)."""
    n = eval_cycles
    if not (n >= 2 and max_cycles >= warmup_cycles + 2 * n):
        return warmup_cycles, float("nan")
    for recorded in range(warmup_cycles + 2 * n, max_cycles + 1):
        if agree(series[recorded - 2 * n : recorded - n], series[recorded - n : recorded], detect, collapse):
            return recorded - n, 1.0
    return max_cycles - n, 0.0


def standard_error(stretch: np.ndarray, n_mean: int, is_count: bool) -> float:
    """SE of a mean over n_mean cycles from the spread and lag-1 autocorrelation of a
    stretch of cycles (the window and its check window)."""
    x = stretch.astype(np.float64)
    n = len(x)
    mean, var = _segment(x)
    rho = float(((x[:-1] - mean) * (x[1:] - mean)).sum() / (var * (n - 1))) if var > 0 else 0.0
    rho = min(max(rho, RHO_MIN), RHO_MAX)
    if is_count:
        var = max(var, 1.0 / (n + 2))
    return float(np.sqrt(var * (1 + rho) / (1 - rho) / n_mean))


def window_stats(
    series: np.ndarray, warmup: int, eval_cycles: int, checked: bool, metrics=range(N_METRICS)
) -> dict[int, tuple]:
    """{metric column: (mean, std, se)} over cycles warmup .. warmup + eval_cycles - 1."""
    n = eval_cycles
    start, span = (warmup - n, 2 * n) if checked and warmup >= n else (warmup, n)
    out = {}
    for m in metrics:
        window = series[warmup : warmup + n, m].astype(np.float64)
        se = standard_error(series[start : start + span, m], n, m in COUNTS) if n > 1 else np.nan
        out[m] = (window.mean(), window.std(ddof=1) if n > 1 else np.nan, se)
    return out
