"""Per-cycle series on the device: when a design is stationary, and its statistics.

The integrator writes each engine cycle's metrics of each design into ``series``
[n, K, N_SERIES] (float32, layout.SERIES). Two kernels read it where the run was:

- ``settle``, after each cycle, for the designs still running: has this design reached
  the end of an evaluation window that starts after its start-up transient? It writes
  the window's first cycle (the warm-up used) and whether the design is done, stationary
  or not (docs/convergence.md, "Warm-up until stationary").
- ``window_stats``, once per batch: each metric's mean, standard deviation and standard
  error over the design's window, its smallest bore margin and how many of its cycles
  were locked (kernels/lock.py), into ``stats``.

Nothing here knows about files or the host; the rules are MODEL.md §6's.
"""

from __future__ import annotations

import warp as wp

from pistonnes.kernels.cache import built_once
from pistonnes.kernels.lock import LOCK_FLOOR, LOCK_PERIODS, LOCK_RUN, LOCK_TOLERANCE
from pistonnes.kernels.tuning import cpu_compiler_flags
from pistonnes.model.layout import (
    EXCURSION,
    FLAG_DIVERGED,
    ONE_PENDULUM,
    S_BORE_MIN,
    S_CYCLES,
    S_LOCKED,
    S_LOCKED_END,
    S_STATIONARY,
    S_WARMUP,
    Model,
)
from pistonnes.model.metrics import is_count, owned_by, piston_metrics

f32 = wp.float32
f64 = wp.float64

RUNNING, SETTLED, UNSETTLED = 0, 1, 2  # settle's verdict on a design, in ``state``

# The stationarity check (docs/convergence.md, "Warm-up until stationary"): the window,
# the last eval_cycles cycles, is accepted when the eval_cycles before it (the check
# window) agree with it: for each metric of detected(model) (the metrics table's
# ``watched``) the two means differ by less than Z_CHECK combined standard errors, and
# each absorber's metrics of collapsing(model) (``spread_watched``: a pendulum's peak
# angles, every pendulum's alike) keep their cycle-to-cycle spread (a spread that falls
# VARIANCE_RATIO-fold marks a pendulum locking into a periodic orbit).
# Chosen from the study in benchmarks/stationarity.py.
DETECT_PISTON = tuple(m.name for m in piston_metrics() if m.watched)
COUNT_METRICS = tuple(m.name for m in piston_metrics() if is_count(m))
Z_CHECK = 2.0
VARIANCE_RATIO = 10.0
RELATIVE_FLOOR = 1.0e-6  # of a mean: float32 rounding, below which two means are equal
RHO_MIN, RHO_MAX = -0.5, 0.9  # the lag-1 autocorrelation a standard error takes, clipped


def _per_absorber(model: Model, chosen) -> tuple[int, ...]:
    """Series columns of the absorber metrics ``chosen`` (a test of a table entry) of
    every absorber place (the baseline's unused one too, as its layout has it)."""
    names = [model.column(m.name, j) for j in range(1, model.slots + 1) for m in owned_by(model.absorber) if chosen(m)]
    return tuple(model.series_column(m) for m in names)


def collapsing(model: Model) -> tuple[int, ...]:
    """Series columns of the absorbers' metrics checked for a collapse of their spread."""
    return _per_absorber(model, lambda m: m.spread_watched)


def detected(model: Model) -> tuple[int, ...]:
    """Series columns whose window and check-window means must agree."""
    return tuple(model.series_column(m) for m in DETECT_PISTON) + _per_absorber(model, lambda m: m.watched)


def peak_angles(model: Model) -> tuple[int, ...]:
    """Series columns of every absorber place's peak angle (its type's first metric,
    ``gamma_peak``), which the lock test (kernels/lock.py) reads."""
    name = model.kind.metrics[0][0]
    return tuple(model.series_column(model.column(name, j)) for j in range(1, model.slots + 1))


def counts(model: Model) -> tuple[int, ...]:
    """Series columns of the counts (the metrics table's counts, and sums of counts)."""
    return tuple(model.series_column(m) for m in COUNT_METRICS)


def _mask(indices, length: int):
    """1 at the series columns in ``indices``, else 0: what a kernel loop can index."""
    return wp.constant(wp.types.vector(length, wp.int32)(*(1 if j in indices else 0 for j in range(length))))


def _columns(values):
    """An int32 vector of ``values``, which a kernel loop can index."""
    return wp.constant(wp.types.vector(len(values), wp.int32)(*values))


def checks_stationarity(warmup_cycles: int, eval_cycles: int, max_cycles: int) -> bool:
    """Whether a run of at most max_cycles cycles can hold a check window before its first
    window (eval_cycles >= 2, max_cycles >= warmup_cycles + 2 eval_cycles); if not, the
    warm-up is warmup_cycles and stationarity is not known."""
    return eval_cycles >= 2 and max_cycles >= warmup_cycles + 2 * eval_cycles


def build(real, model=ONE_PENDULUM):
    """The series kernels (settle, window_stats) for ``model`` (layout.Model) and
    parameters in floating-point type ``real``; the 2-DOF baseline's are the
    one-pendulum model's (the same layout). Each kernel is a module of its own, so that
    building another model's (another thread's sweep, say) never reloads a module that
    a launch is using."""
    return _build(real, model.shape)


@built_once
def _build(real, model: Model):
    N_SERIES, N_METRICS = model.n_series, model.n_metrics
    IS_DETECT = _mask(detected(model), N_SERIES)
    IS_COLLAPSE = _mask(collapsing(model), N_SERIES)
    IS_COUNT = _mask(counts(model), N_SERIES)
    # metric m of model.metric_names: its series column and its first stats column
    SERIES_OF = _columns([model.series_column(name) for name in model.metric_names])
    STATS_OF = _columns([model.stat_column(name, 0) for name in model.metric_names])
    WIDEST = model.series_column(EXCURSION)
    IS_PEAK = _mask(peak_angles(model), N_SERIES)
    assert set(collapsing(model)) <= set(detected(model))
    assert LOCK_PERIODS == (1, 2)  # locked() tests these two
    cpu_options = {"cpu_compiler_flags": cpu_compiler_flags()}  # the named target, as the integrator's

    @wp.func
    def segment(series: wp.array3d(dtype=f32), i: int, m: int, start: int, n: int):
        """Mean and sample variance (ddof 1; 0 for one value) of metric m over cycles
        start .. start + n - 1 of design i."""
        total = f64(0.0)
        for j in range(n):
            total = total + f64(series[i, start + j, m])
        mean = total / f64(n)
        squares = f64(0.0)
        for j in range(n):
            dx = f64(series[i, start + j, m]) - mean
            squares = squares + dx * dx
        var = f64(0.0)
        if n > 1:
            var = squares / f64(n - 1)
        return mean, var

    @wp.func
    def agree(series: wp.array3d(dtype=f32), i: int, start: int, n: int) -> bool:
        """Whether cycles start .. start + n - 1 (check window) and the n after them
        (window) of design i agree, by the two tests of detected(model) and
        collapsing(model) (every column of the second is one of the first)."""
        ok = bool(True)  # noqa: UP018 (Warp: a variable, which a loop over more than max_unroll columns may change)
        for m in range(N_SERIES):
            if IS_DETECT[m] != 0:
                mean_c, var_c = segment(series, i, m, start, n)
                mean_w, var_w = segment(series, i, m, start + n, n)
                floor = wp.max(wp.abs(mean_c), wp.abs(mean_w)) * f64(RELATIVE_FLOOR)
                bound = (var_c + var_w) / f64(n) + floor * floor
                d = mean_w - mean_c
                if d * d > f64(Z_CHECK * Z_CHECK) * bound:
                    ok = False
                if IS_COLLAPSE[m] != 0:
                    hi = wp.sqrt(wp.max(var_c, var_w))
                    lo = wp.sqrt(wp.min(var_c, var_w))
                    if hi > f64(1.0e-3) * wp.max(wp.abs(mean_c), wp.abs(mean_w)) and lo * f64(VARIANCE_RATIO) < hi:
                        ok = False
        return ok

    @wp.func
    def standard_error(series: wp.array3d(dtype=f32), i: int, m: int, start: int, n: int, n_mean: int) -> f64:
        """Standard error of a mean over n_mean cycles of metric m, from its spread and
        lag-1 autocorrelation over cycles start .. start + n - 1 (the window, and its
        check window where there is one): sqrt(s^2 (1 + rho) / (1 - rho) / n_mean), rho
        clipped to [RHO_MIN, RHO_MAX]. A count (counts(model)) that never changed over the n
        cycles takes the variance 1/(n + 2) of one cycle in n + 2 differing by one (the
        rule of succession) rather than zero."""
        mean, var = segment(series, i, m, start, n)
        lagged = f64(0.0)
        for j in range(n - 1):
            lagged = lagged + (f64(series[i, start + j, m]) - mean) * (f64(series[i, start + j + 1, m]) - mean)
        rho = f64(0.0)
        if var > f64(0.0):
            rho = lagged / (var * f64(n - 1))
        rho = wp.clamp(rho, f64(RHO_MIN), f64(RHO_MAX))
        if IS_COUNT[m] != 0:
            var = wp.max(var, f64(1.0) / f64(n + 2))
        return wp.sqrt(var * (f64(1.0) + rho) / (f64(1.0) - rho) / f64(n_mean))

    @wp.func
    def repeats(series: wp.array3d(dtype=f32), i: int, j: int, lag: int) -> bool:
        """Whether every pendulum's peak angle of cycle j repeats cycle j - lag's
        (kernels/lock.py: within LOCK_TOLERANCE of itself, both above LOCK_FLOOR)."""
        ok = bool(True)  # noqa: UP018 (Warp: a variable that the loop may change)
        for m in range(N_SERIES):
            if IS_PEAK[m] != 0:
                a = f64(series[i, j - lag, m])
                b = f64(series[i, j, m])
                if not (a > f64(LOCK_FLOOR) and b > f64(LOCK_FLOOR)):
                    ok = False
                elif wp.abs(b - a) > f64(LOCK_TOLERANCE) * wp.max(a, b):
                    ok = False
        return ok

    @wp.func
    def locked_at(series: wp.array3d(dtype=f32), i: int, j: int, lag: int) -> bool:
        """Whether the LOCK_RUN - 1 cycles up to j each repeat the cycle ``lag`` before them."""
        ok = j >= LOCK_RUN - 2 + lag
        if ok:
            for back in range(LOCK_RUN - 1):
                if not repeats(series, i, j - back, lag):
                    ok = False
        return ok

    @wp.func
    def locked(series: wp.array3d(dtype=f32), i: int, j: int) -> bool:
        """Whether cycle j of design i is locked: in an orbit of one or two engine cycles
        (kernels/lock.py, LOCK_PERIODS)."""
        one = locked_at(series, i, j, 1)
        two = locked_at(series, i, j, 2)
        return one or two

    @wp.kernel(module="unique", enable_backward=False, module_options=cpu_options)
    def settle(
        series: wp.array3d(dtype=f32),
        active: wp.array(dtype=wp.int32),
        first: int,
        running: wp.array(dtype=wp.int32),
        queue: int,
        flags: wp.array(dtype=wp.int32),
        begin: wp.array(dtype=wp.int32),
        k: int,
        warmup: wp.array(dtype=wp.int32),
        eval_cycles: int,
        max_cycles: int,
        budget: int,
        stats: wp.array2d(dtype=f64),
        state: wp.array(dtype=wp.int32),
    ):
        """After the batch's launch cycle k, the own cycle k - begin[i] of design i
        (k - begin[i] + 1 cycles recorded), of the designs active[first] ..
        active[first + running[queue] - 1] (a thread beyond returns): SETTLED
        once its last eval_cycles cycles (the window) follow at least warmup[i] cycles
        (its least warm-up: pistonnes.solver.warmup) and
        agree with the eval_cycles before them; UNSETTLED when ``budget`` cycles past its
        first chance (warmup[i] + 2 eval_cycles), or the run's last cycle (max_cycles - 1),
        are done without that, with the last cycles as its window. Where
        the run cannot hold a check (checks_stationarity), the window follows
        warmup_cycles and stationarity stays unknown (NaN). Writes S_WARMUP (the window's
        first cycle) and S_STATIONARY of stats."""
        t = wp.tid()
        if t >= running[queue]:
            return
        i = int(active[first + t])
        if flags[i] == wp.static(FLAG_DIVERGED):
            state[i] = UNSETTLED
            return
        recorded = k - int(begin[i]) + 1
        n = eval_cycles
        warmup_cycles = warmup[i]
        if not (n >= 2 and max_cycles >= warmup_cycles + 2 * n):
            if recorded >= warmup_cycles + n:
                state[i] = SETTLED
                stats[i, S_WARMUP] = f64(warmup_cycles)
                stats[i, S_STATIONARY] = f64(wp.nan)
            return
        if recorded >= warmup_cycles + 2 * n:
            if agree(series, i, recorded - 2 * n, n):
                state[i] = SETTLED
                stats[i, S_WARMUP] = f64(recorded - n)
                stats[i, S_STATIONARY] = f64(1.0)
                return
        if recorded >= wp.min(max_cycles, warmup_cycles + 2 * n + budget):
            state[i] = UNSETTLED
            stats[i, S_WARMUP] = f64(recorded - n)
            stats[i, S_STATIONARY] = f64(0.0)

    @wp.kernel(module="unique", enable_backward=False, module_options=cpu_options)
    def window_stats(
        series: wp.array3d(dtype=f32),
        params: wp.array2d(dtype=real),
        flags: wp.array(dtype=wp.int32),
        eval_cycles: int,
        stats: wp.array2d(dtype=f64),
    ):
        """Mean, standard deviation (ddof 1) and standard error (standard_error, over the
        window and, where stationarity was checked, its check window) of each metric
        over the window of design i, cycles S_WARMUP .. S_WARMUP + eval_cycles - 1; the
        window's smallest bore margin B/2 - max excursion [m]; its cycle count."""
        i = wp.tid()
        if flags[i] == wp.static(FLAG_DIVERGED):
            return
        n = eval_cycles
        w = int(stats[i, S_WARMUP])
        checked = not wp.isnan(stats[i, S_STATIONARY])
        start = w
        span = n
        if checked and w >= n:
            start = w - n
            span = 2 * n
        for metric in range(wp.static(N_METRICS)):
            m = SERIES_OF[metric]
            column = STATS_OF[metric]
            mean, var = segment(series, i, m, w, n)
            stats[i, column] = mean
            if n > 1:
                stats[i, column + 1] = wp.sqrt(var)
                stats[i, column + 2] = standard_error(series, i, m, start, span, n)
            else:
                stats[i, column + 1] = f64(wp.nan)
                stats[i, column + 2] = f64(wp.nan)
        widest = f32(0.0)
        for j in range(n):
            widest = wp.max(widest, series[i, w + j, wp.static(WIDEST)])
        stats[i, S_BORE_MIN] = f64(real(0.5) * params[i, wp.static(model.P["bore"])]) - f64(widest)
        stats[i, S_CYCLES] = f64(n)
        n_locked = int(0)  # noqa: UP018 (Warp: a variable, which the loop changes)
        last = bool(False)  # noqa: UP018 (Warp: a variable, which the loop changes) the window's last cycle
        for j in range(n):
            last = locked(series, i, w + j)
            if last:
                n_locked = n_locked + 1
        stats[i, S_LOCKED] = f64(n_locked)
        stats[i, S_LOCKED_END] = wp.where(last, f64(1.0), f64(0.0))

    assert N_SERIES == N_METRICS + 1
    return settle, window_stats
