"""Warm-up until stationary, and standard errors that hold for every design (MODEL.md §6,
docs/convergence.md "Warm-up until stationary")."""

import dataclasses

import numpy as np
import pytest

from benchmarks.stationarity import METRICS, calibration, rms, summary
from pistonnes.analysis.estimates import metric_columns
from pistonnes.config import Config
from pistonnes.drive.tables import OperatingPoint, build_drive
from pistonnes.kernels.lock import locked_cycles
from pistonnes.model.layout import (
    BASELINE,
    MEAN,
    ONE_PENDULUM,
    S_LOCKED,
    S_LOCKED_END,
    S_STATIONARY,
    S_WARMUP,
    SE,
    STD,
    P,
    stat_column,
)
from pistonnes.solver.runner import Batch, design_row, integrate
from pistonnes.solver.warmup import least_warmup

from .helpers import drawn_starts
from .reference import series_numpy

GAMMA = ONE_PENDULUM.series_column("gamma_peak")


def _designs(cfg: Config, pairs) -> np.ndarray:
    params = np.repeat(design_row(cfg)[None, :], len(pairs), axis=0)
    for row, (k_t, c_t) in zip(params, pairs, strict=True):
        row[P["k_t"]], row[P["c_t"]] = k_t, c_t
    return params


STARTS = 8  # starts of each design in the tests of one design's behaviour


def _from_starts(cfg: Config, pairs, seed: int, keep_series: bool = False):
    """Each (k_t, c_t) of ``pairs`` integrated from STARTS starts of its own drawn from
    ``seed`` (row j STARTS + r: start r of pair j), with the default solver: the result,
    its metric_columns rows, and the parameter rows."""
    s = cfg.solver
    drive = build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles)
    params = np.repeat(_designs(cfg, pairs), STARTS, axis=0)
    initial = drawn_starts(params[:, P["clearance"]], seed)
    batch = Batch(params, np.zeros(len(params), np.int64), (drive,), initial)
    res = integrate(batch, s, ONE_PENDULUM, "cpu", keep_series=keep_series)
    return res, metric_columns(res.stats, res.flags, ONE_PENDULUM), params


@pytest.fixture(scope="module")
def study(start_seed):
    return calibration(reduced=False, start_seed=start_seed)


@pytest.mark.statistical
def test_two_disjoint_windows_agree_within_their_standard_errors_for_every_damping(study):
    """For 252 designs (k_t 10-110 in 21 steps, c_t 0-0.045, 3500 and 4000 rpm), each from
    a start of its own drawn from the statistical tests' seed, the window a run reports
    and the next window of the same trajectory differ by z = (mean_A - mean_B) /
    sqrt(se_A^2 + se_B^2) with rms within 0.72-1.35 for every c_t (severity top and
    bottom, energy; over the designs found stationary), |z| > 3 in at most 2 % of the
    comparisons, and at most 20 % of the designs with c_t >= 0.0025 unsettled.

    Bounds for a false alarm below 1e-3 on any realisation, from 776 designs per c_t
    under other seeds (benchmarks/stationarity.py: the reduced study under 20 seeds, this
    one under 8), their rms z 0.99-1.10 by c_t, resampled design by design (a design's
    three z's together: they move together). The rms of 42 resampled designs leaves
    0.72-1.35 in 2.6e-4 of draws over the six values of c_t; |z| > 3 was 16 of 13968
    comparisons (0.1 %: over 2 % of about 750 is beyond any realisation), and no design
    of 4656 unsettled."""
    table = summary(study)
    assert len(study.drop_duplicates(["speed_rpm", "k_t", "c_t"])) >= 250
    for row in table.itertuples():
        assert 0.72 <= row.rms_all <= 1.35, (row.c_t, row.rms_all)
    stationary = study[study["stationary"] & study["metric"].isin(METRICS)]
    assert np.mean(np.abs(stationary["z"]) > 3) <= 0.02
    damped = table[table["c_t"] >= 0.0025]
    assert damped["unsettled"].sum() <= 0.2 * damped["designs"].sum()


@pytest.mark.statistical
def test_the_old_fixed_warm_up_fails_the_same_check(study):
    """The check can fail: three warm-up cycles and std/sqrt(n) standard errors, on the
    same trajectories, leave lightly damped pendulums (c_t = 0.0025 N m s/rad, about two
    decay times 2 m_t L_t^2 / c_t in three cycles, and a pendulum that locks into a
    periodic orbit tens of cycles later) with rms z above 1.3, which the default rule's z's
    at this c_t exceed in 3e-5 of resampled sets.

    Its z's are heavy-tailed (a few designs far off, others not): the 776 designs at this
    c_t under other seeds (as above) give rms 2.02, and the rms of 42 of them resampled
    design by design falls to 1.3 in 4e-4 of draws; the reduced study's 22 designs would
    miss it in 0.5 % of realisations, hence the full set of k_t here."""
    light = study[np.isclose(study["c_t"], 0.0025) & study["metric"].isin(METRICS)]
    assert rms(light["z_old"]) > 1.3, rms(light["z_old"])


@pytest.mark.statistical
def test_a_pendulum_that_locks_into_a_periodic_orbit_is_measured_after_it_has_locked(start_seed):
    """At 3000 rpm a pendulum with c_t = 0.01 N m s/rad locks into a periodic orbit some
    cycles after its start (its per-cycle peak angle then repeats to 0.1 %); one with
    c_t = 0.045 stays a small forced response. Eight starts of each, drawn from the
    statistical tests' seed. The first is measured only after the lock: every start has
    locked before its window begins, is stationary there, and its peak angle keeps
    within 0.1 % through the window. The second needs little more than its least warm-up
    (30 decay times of 5 ms: 4 cycles) and one check window: on average at most 5 cycles
    more over its starts, where any wait for the check is a chance disagreement of two
    windows.

    From 3000 starts of each (other seeds): every start of the first locked, by cycle
    2-23 against a window from cycle 27; its gamma_peak_std / gamma_peak was 4.2e-4 +-
    1.0e-4, above 8e-4 in 0.1 % of starts and falling sevenfold each 1e-4 beyond (1e-3:
    about 2e-5 a start). The second's extra cycles averaged 1.0 (0 in two thirds of the
    starts, at most 14): the mean of 8 exceeds 5 in 2e-5 of resampled sets. Both ended with
    a step at max_iter (not_converged) once in 3000 starts; such a start is left out, and
    more than one of the 16 (probability 1e-5) fails the test."""
    cfg = Config().replace(**{"speed.speed_rpm": 3000.0})
    s = cfg.solver
    res, rows, params = _from_starts(cfg, [(50.0, 0.01), (50.0, 0.045)], start_seed, keep_series=True)
    ok = (rows["status"] == "ok").to_numpy()
    assert ok.sum() >= 2 * STARTS - 1, rows["status"].tolist()
    for r in np.flatnonzero(ok[:STARTS]):
        locking = rows.iloc[r]
        assert bool(locking["stationary"]), r
        gamma = res.series[r, :, GAMMA].astype(float)
        lock = next((k for k in range(s.max_cycles - 5) if np.ptp(gamma[k : k + 5]) < 1e-3 * gamma[k]), None)
        assert lock is not None and lock <= locking["warmup_used"], (r, lock, locking["warmup_used"])
        assert locking["gamma_peak_std"] < 1e-3 * locking["gamma_peak"], r
    least = least_warmup(params[STARTS:], np.full(STARTS, 120.0 / 3000.0), ONE_PENDULUM, s)
    damped = rows.iloc[STARTS:][ok[STARTS:]]
    extra = damped["warmup_used"].to_numpy() - least[ok[STARTS:]] - s.eval_cycles
    assert (extra >= 0).all() and extra.mean() <= 5.0, extra
    assert (damped["gamma_peak_std"] > 0.0).all()


def test_the_kernels_decide_and_estimate_as_their_numpy_reference():
    """settle and window_stats on the device follow their definitions (tests/reference/
    series_numpy.py) design by design, each with its least warm-up (pistonnes.solver.warmup)
    and its budget (settle_budget_cycles past its first chance):
    the window's first cycle, the verdict (stationary,
    unsettled within a budget too small, or unchecked with a fixed warm-up) and each
    metric's mean, std and standard error of the window; and how many of the window's
    cycles were locked into a periodic orbit (kernels/lock.py's rule in numpy)."""
    base = Config().replace(**{"speed.speed_rpm": 4200.0})
    pairs = [(k_t, c_t) for k_t in (10.0, 60.0, 110.0) for c_t in (0.0, 0.0025, 0.01, 0.045)]
    verdicts, locks = set(), set()
    for solver in (
        base.solver,
        dataclasses.replace(base.solver, max_warmup_cycles=14),
        dataclasses.replace(base.solver, warmup_cycles=2, max_warmup_cycles=2, eval_cycles=4),
    ):
        drive = build_drive(OperatingPoint.from_config(base), solver.dt, solver.max_cycles)
        params = _designs(base, pairs)
        res = integrate(
            Batch(params, np.zeros(len(pairs), np.int64), (drive,)), solver, ONE_PENDULUM, "cpu", keep_series=True
        )
        least = least_warmup(params, np.full(len(pairs), 120.0 / 4200.0), ONE_PENDULUM, solver)
        for i in range(len(pairs)):
            end = min(solver.max_cycles, least[i] + 2 * solver.eval_cycles + solver.settle_budget_cycles)
            warmup, stationary = series_numpy.settle(res.series[i], least[i], solver.eval_cycles, end)
            assert res.stats[i, S_WARMUP] == warmup, (solver, pairs[i])
            np.testing.assert_equal(res.stats[i, S_STATIONARY], stationary)
            verdicts.add(stationary if stationary == stationary else "unchecked")
            want = series_numpy.window_stats(
                res.series[i], warmup, solver.eval_cycles, checked=stationary == stationary
            )
            for m, name in enumerate(ONE_PENDULUM.series[:11]):
                for which, value in zip((MEAN, STD, SE), want[m], strict=True):
                    got = res.stats[i, stat_column(name, which)]
                    assert got == pytest.approx(value, rel=1e-12, abs=1e-300), (name, which)
            w, n = int(warmup), solver.eval_cycles
            locked = locked_cycles(res.series[i, : w + n, GAMMA])[w:]
            assert res.stats[i, S_LOCKED] == locked.sum() and res.stats[i, S_LOCKED_END] == locked[-1], pairs[i]
            locks.add(bool(locked[-1]))
    assert verdicts == {1.0, 0.0, "unchecked"}, "every verdict is exercised"
    assert locks == {True, False}, "locked and unlocked windows are exercised"


def test_a_design_s_result_does_not_depend_on_the_designs_that_finish_beside_it():
    """Designs that settle at different cycles leave the batch at different launches (the
    active list is compacted after each cycle): each design's statistics equal, bit for
    bit, those of the same design integrated alone (MODEL.md §7 item 9)."""
    cfg = Config().replace(**{"speed.speed_rpm": 3500.0})
    s = cfg.solver
    drive = build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles)
    pairs = [(20.0, 0.0025), (65.0, 0.045), (110.0, 0.01), (40.0, 0.0)]
    params = _designs(cfg, pairs)
    together = integrate(Batch(params, np.zeros(len(pairs), np.int64), (drive,)), s, ONE_PENDULUM, "cpu")
    assert len(set(together.stats[:, S_WARMUP])) > 1, "the designs settle at different cycles"
    for i in range(len(pairs)):
        alone = integrate(Batch(params[i : i + 1], np.zeros(1, np.int64), (drive,)), s, ONE_PENDULUM, "cpu")
        np.testing.assert_array_equal(alone.stats[0], together.stats[i])


@pytest.mark.statistical
def test_the_piston_without_absorber_is_stationary_after_its_first_windows(start_seed):
    """The 2-DOF piston has no slow mode (its only motion is the contact-damped rocking
    in the clearance), so its baseline settles at once: at 3000 and 4200 rpm, from 16
    starts drawn from the statistical tests' seed, every start is stationary, with on
    average at most 2.5 cycles beyond the least warm-up and its check window. (Its
    pendulum columns are zero cycle after cycle, which must count as agreeing.)

    Any wait is a chance disagreement of two windows (the check's z of 2 on three
    metrics): over 4000 starts at each speed, 84-86 % needed none, the mean was 0.37 and
    0.31 cycles and the most 10 and 13, the share needing more than x falling about
    twofold each cycle (so 150 cycles, an unsettled start, is beyond any realisation).
    The mean of 16 resampled starts exceeded 2 in 3e-5 of draws and 2.5 in none of
    4e5, and no start of the 8000 failed."""
    for rpm in (3000.0, 4200.0):
        cfg = Config().replace(**{"speed.speed_rpm": rpm})
        s = cfg.solver
        drive = build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles)
        params = np.repeat(design_row(cfg)[None, :], 16, axis=0)
        initial = drawn_starts(params[:, P["clearance"]], start_seed, model=BASELINE)
        res = integrate(Batch(params, np.zeros(16, np.int64), (drive,), initial), s, BASELINE, "cpu")
        rows = metric_columns(res.stats, res.flags, BASELINE)
        assert (rows["status"] == "ok").all() and rows["stationary"].all(), rpm
        extra = rows["warmup_used"] - (s.warmup_cycles + s.eval_cycles)
        assert (extra >= 0).all() and extra.mean() <= 2.5, (rpm, extra.tolist())


@pytest.mark.statistical
def test_a_captured_pendulum_is_seen_locked_and_an_undamped_or_stiffly_damped_one_is_not(start_seed):
    """NES capture (kernels/lock.py): at 3000 rpm, from eight starts each drawn from the
    statistical tests' seed, a pendulum with c_t = 0.01 N m s/rad locks into a periodic
    orbit within its warm-up, so every cycle of its window is locked and it is locked at
    the end; an undamped one (c_t = 0) keeps swinging irregularly with the slap, locked
    by chance in at most 5 % of its window cycles and at the end of at most one start;
    and a heavily damped one (c_t = 0.045) is a small forced response (peak angle about
    2 mrad, below the lock floor): never locked.

    From 3000 starts of each (other seeds): the first locked in every start, first at
    cycle 3-11 (the counts falling threefold each cycle from 8, so cycle 26, its window's
    earliest start, is beyond any realisation), and stayed locked; the undamped one had
    97.8 % of its windows without a locked cycle (at most 3 of 10) and 4 starts locked at
    the end: over 8 resampled starts more than 5 % locked in 1.3e-4 of draws, more than
    one locked at the end in 5e-5; peak angles at most 1.7 mrad damped and at least 0.43
    rad undamped. A start that ends with a step at max_iter (not_converged, once in 3000
    starts) is left out, and more than one of the 24 fails the test (3e-5)."""
    cfg = Config().replace(**{"speed.speed_rpm": 3000.0})
    _, rows, _ = _from_starts(cfg, [(50.0, 0.01), (50.0, 0.0), (50.0, 0.045)], start_seed)
    ok = (rows["status"] == "ok").to_numpy()
    assert ok.sum() >= 3 * STARTS - 1, rows["status"].tolist()
    captured, undamped, damped = (
        rows.iloc[j * STARTS : (j + 1) * STARTS][ok[j * STARTS : (j + 1) * STARTS]] for j in range(3)
    )
    assert (captured["locked_share"] == 1.0).all() and captured["locked_end"].all()
    assert undamped["locked_share"].mean() <= 0.05 and undamped["locked_end"].sum() <= 1, undamped[
        "locked_share"
    ].tolist()
    assert (damped["locked_share"] == 0.0).all() and not damped["locked_end"].any()
    assert damped["gamma_peak"].max() < 0.01 < undamped["gamma_peak"].min()


def test_a_damped_pendulum_waits_its_decay_times_before_its_window_is_checked():
    """warmup_decay_times = N: a pendulum's check window starts no earlier than N decay
    times tau = 2 m_t L_t^2 / c_t in engine cycles (here c_t = 0.0025 N m s/rad at 4200 rpm:
    m_t = 0.125 x 0.36 kg, L_t = 0.05 m, tau = 0.09 s = 3.15 cycles, 30 tau = 95 cycles),
    and no later than max_warmup_cycles - eval_cycles; an undamped one (no decay, no
    capture) and the 2-DOF piston only warmup_cycles."""
    cfg = Config().replace(**{"speed.speed_rpm": 4200.0})
    s = cfg.solver
    params = _designs(cfg, [(60.0, 0.0025), (60.0, 0.0), (60.0, 1e-5), (60.0, 0.045)])
    cycle = 120.0 / 4200.0
    tau = 2.0 * 0.125 * 0.36 * 0.05**2 / np.array([0.0025, 1e-5, 0.045])
    want = [int(np.ceil(30.0 * tau[0] / cycle)), s.warmup_cycles, s.max_warmup_cycles - s.eval_cycles]
    want.append(max(s.warmup_cycles, int(np.ceil(30.0 * tau[2] / cycle))))
    assert least_warmup(params, np.full(4, cycle), ONE_PENDULUM, s).tolist() == want
    assert least_warmup(params, np.full(4, cycle), BASELINE, s).tolist() == [s.warmup_cycles] * 4
    res = integrate(
        Batch(params[:1], np.zeros(1, np.int64), (build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles),)),
        s,
        ONE_PENDULUM,
        "cpu",
    )
    assert res.stats[0, S_WARMUP] >= want[0] + s.eval_cycles
