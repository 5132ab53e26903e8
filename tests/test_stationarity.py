"""Warm-up until stationary, and standard errors that hold for every design (MODEL.md §6,
docs/convergence.md "Warm-up until stationary")."""

import dataclasses

import numpy as np
import pytest

from benchmarks.stationarity import METRICS, calibration, rms, summary
from pistonnes.config import Config
from pistonnes.drive.tables import OperatingPoint, build_drive
from pistonnes.kernels.lock import locked_cycles
from pistonnes.layout import MEAN, S_LOCKED, S_LOCKED_END, S_STATIONARY, S_WARMUP, SE, SERIES, STD, P, stat_column
from pistonnes.statistics import metric_columns
from pistonnes.sweep.runner import Batch, design_row, integrate
from pistonnes.sweep.warmup import least_warmup

from .reference import series_numpy

GAMMA = SERIES.index("gamma_peak")


def _designs(cfg: Config, pairs) -> np.ndarray:
    params = np.repeat(design_row(cfg)[None, :], len(pairs), axis=0)
    for row, (k_t, c_t) in zip(params, pairs, strict=True):
        row[P["k_t"]], row[P["c_t"]] = k_t, c_t
    return params


@pytest.fixture(scope="module")
def study():
    return calibration(reduced=True)


def test_two_disjoint_windows_agree_within_their_standard_errors_for_every_damping(study):
    """For 132 designs (k_t 10-110, c_t 0-0.045, 3500 and 4000 rpm), the window a run
    reports and the next window of the same trajectory differ by z = (mean_A - mean_B) /
    sqrt(se_A^2 + se_B^2) with rms within 0.8-1.25 for every c_t (severity top and
    bottom, energy; over the designs found stationary), |z| > 3 in at most 2 % of the
    comparisons, and at most 20 % of the designs with c_t >= 0.0025 unsettled."""
    table = summary(study)
    assert len(study.drop_duplicates(["speed_rpm", "k_t", "c_t"])) >= 100
    for row in table.itertuples():
        assert 0.8 <= row.rms_all <= 1.25, (row.c_t, row.rms_all)
    stationary = study[study["stationary"] & study["metric"].isin(METRICS)]
    assert np.mean(np.abs(stationary["z"]) > 3) <= 0.02
    damped = table[table["c_t"] >= 0.0025]
    assert damped["unsettled"].sum() <= 0.2 * damped["designs"].sum()


def test_the_old_fixed_warm_up_fails_the_same_check(study):
    """The check can fail: three warm-up cycles and std/sqrt(n) standard errors, on the
    same trajectories, leave lightly damped pendulums (c_t = 0.0025 N m s/rad, about two
    decay times 2 m_t L_t^2 / c_t in three cycles, and a pendulum that locks into a
    periodic orbit tens of cycles later) with rms z well above 1.25."""
    light = study[np.isclose(study["c_t"], 0.0025) & study["metric"].isin(METRICS)]
    assert rms(light["z_old"]) > 1.5


def test_a_pendulum_that_locks_into_a_periodic_orbit_is_measured_after_it_has_locked():
    """At 3000 rpm a pendulum with c_t = 0.01 N m s/rad grows from rest and locks into a
    periodic orbit after about ten cycles (its per-cycle peak angle then repeats to 0.1 %); one
    with c_t = 0.045 stays a small forced response from the start. The first is measured
    only after the lock: its window starts later, and its peak angle keeps within 0.1 % there.
    The second needs no more than its least warm-up (30 decay times of 5 ms: 4 cycles) and
    one check window."""
    cfg = Config().replace(**{"speed.speed_rpm": 3000.0})
    s = cfg.solver
    drive = build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles)
    params = _designs(cfg, [(50.0, 0.01), (50.0, 0.045)])
    res = integrate(Batch(params, np.zeros(2, np.int64), (drive,)), s, True, "cpu", keep_series=True)
    locking, damped = (metric_columns(res.stats, res.flags, True).iloc[k] for k in (0, 1))
    assert locking["status"] == "ok" and bool(locking["stationary"])
    gamma = res.series[0, :, GAMMA].astype(float)
    lock = next(k for k in range(s.max_cycles - 5) if np.ptp(gamma[k : k + 5]) < 1e-3 * gamma[k])
    assert 5 <= lock <= 20, lock
    assert locking["warmup_used"] >= lock and locking["gamma_peak_std"] < 1e-3 * locking["gamma_peak"]
    least = least_warmup(params, np.full(2, 120.0 / 3000.0), True, s)[1]
    assert damped["status"] == "ok" and damped["warmup_used"] == least + s.eval_cycles
    assert damped["gamma_peak_std"] > 0.0


def test_the_kernels_decide_and_estimate_as_their_numpy_reference():
    """settle and window_stats on the device follow their definitions (tests/reference/
    series_numpy.py) design by design, each with its least warm-up (pistonnes.sweep.warmup)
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
        res = integrate(Batch(params, np.zeros(len(pairs), np.int64), (drive,)), solver, True, "cpu", keep_series=True)
        least = least_warmup(params, np.full(len(pairs), 120.0 / 4200.0), True, solver)
        for i in range(len(pairs)):
            end = min(solver.max_cycles, least[i] + 2 * solver.eval_cycles + solver.settle_budget_cycles)
            warmup, stationary = series_numpy.settle(res.series[i], least[i], solver.eval_cycles, end)
            assert res.stats[i, S_WARMUP] == warmup, (solver, pairs[i])
            np.testing.assert_equal(res.stats[i, S_STATIONARY], stationary)
            verdicts.add(stationary if stationary == stationary else "unchecked")
            want = series_numpy.window_stats(
                res.series[i], warmup, solver.eval_cycles, checked=stationary == stationary
            )
            for m, name in enumerate(SERIES[:11]):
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
    together = integrate(Batch(params, np.zeros(len(pairs), np.int64), (drive,)), s, True, "cpu")
    assert len(set(together.stats[:, S_WARMUP])) > 1, "the designs settle at different cycles"
    for i in range(len(pairs)):
        alone = integrate(Batch(params[i : i + 1], np.zeros(1, np.int64), (drive,)), s, True, "cpu")
        np.testing.assert_array_equal(alone.stats[0], together.stats[i])


def test_the_piston_without_absorber_is_stationary_after_its_first_windows():
    """The 2-DOF piston has no slow mode (its only motion is the contact-damped rocking
    in the clearance), so its baseline settles at once: at 3000 and 4200 rpm it is
    stationary, with at most a few cycles beyond the least warm-up. (Its pendulum
    columns are zero cycle after cycle, which must count as agreeing.)"""
    for rpm in (3000.0, 4200.0):
        cfg = Config().replace(**{"speed.speed_rpm": rpm})
        s = cfg.solver
        drive = build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles)
        res = integrate(Batch(design_row(cfg)[None, :], np.zeros(1, np.int64), (drive,)), s, False, "cpu")
        row = metric_columns(res.stats, res.flags, False).iloc[0]
        assert row["status"] == "ok" and bool(row["stationary"]), rpm
        assert row["warmup_used"] <= s.warmup_cycles + s.eval_cycles + 5, (rpm, row["warmup_used"])


def test_a_captured_pendulum_is_seen_locked_and_an_undamped_or_stiffly_damped_one_is_not():
    """NES capture (kernels/lock.py): at 3000 rpm a pendulum with c_t = 0.01 N m s/rad
    locks into a periodic orbit within its warm-up, so every cycle of its window is
    locked and it is locked at the end; an undamped one (c_t = 0) keeps swinging
    irregularly with the slap, and a heavily damped one (c_t = 0.045) is a small forced
    response (peak angle about 2 mrad, below the lock floor): neither is ever locked."""
    cfg = Config().replace(**{"speed.speed_rpm": 3000.0})
    s = cfg.solver
    drive = build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles)
    params = _designs(cfg, [(50.0, 0.01), (50.0, 0.0), (50.0, 0.045)])
    res = integrate(Batch(params, np.zeros(3, np.int64), (drive,)), s, True, "cpu")
    rows = metric_columns(res.stats, res.flags, True)
    assert rows["locked_share"].tolist() == [1.0, 0.0, 0.0]
    assert rows["locked_end"].tolist() == [True, False, False]
    assert rows["gamma_peak"].iloc[2] < 0.01 < rows["gamma_peak"].iloc[1]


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
    assert least_warmup(params, np.full(4, cycle), True, s).tolist() == want
    assert least_warmup(params, np.full(4, cycle), False, s).tolist() == [s.warmup_cycles] * 4
    res = integrate(
        Batch(params[:1], np.zeros(1, np.int64), (build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles),)),
        s,
        True,
        "cpu",
    )
    assert res.stats[0, S_WARMUP] >= want[0] + s.eval_cycles
