"""`pistonnes run`'s per-cycle table (solver.single.cycle_frame): each engine cycle's
metrics and whether the pendulum was locked into a periodic orbit (NES capture,
kernels/lock.py)."""

import numpy as np
import pytest

from pistonnes.config import Config
from pistonnes.kernels.lock import LOCK_RUN, locked_cycles
from pistonnes.solver.single import cycle_frame, run_single

from .helpers import drawn_starts


def _cycles(c_t: float, seed: int):
    """`pistonnes run` of k_t = 50 N m/rad^3 and ``c_t`` at 3000 rpm from a start drawn
    from ``seed`` (the statistical tests'): the run and its per-cycle table."""
    cfg = Config().replace(**{"speed.speed_rpm": 3000.0, "absorber.k_t": 50.0, "absorber.c_t": c_t})
    start = drawn_starts([cfg.piston.clearance], seed)[0]
    run = run_single(cfg, device="cpu", stride=1000, initial=start)
    return run, cycle_frame(run)


@pytest.fixture(scope="module")
def captured(start_seed):
    return _cycles(0.01, start_seed)


@pytest.fixture(scope="module")
def undamped(start_seed):
    return _cycles(0.0, start_seed)


@pytest.mark.statistical
def test_a_lightly_damped_pendulum_locks_after_some_cycles_and_stays_locked(captured):
    """At 3000 rpm a pendulum with k_t = 50 N m/rad^3, c_t = 0.01 N m s/rad locks within
    20 cycles of its start: no cycle before the lock is locked, every one after it is,
    and so is every cycle of its evaluation window (locked_share 1).

    Over 3000 other starts every one locked, first at cycle 3-11 (the counts falling
    threefold each cycle beyond 6: cycle 20 is beyond any realisation), and none
    unlocked again; one ended with a step at max_iter (not_converged: no metrics), a
    probability of about 3e-4."""
    run, cycles = captured
    rows = cycles[cycles["model"] == "3dof"]
    locked = rows["locked"].to_numpy(dtype=bool)
    first = int(np.argmax(locked))
    assert locked.any() and LOCK_RUN - 1 <= first <= 20, first
    assert not locked[:first].any() and locked[first:].all()
    assert rows.loc[rows["window"].to_numpy(dtype=bool), "locked"].all()
    assert run.metrics.set_index("model").loc["3dof", "locked_share"] == 1.0


@pytest.mark.statistical
def test_an_undamped_pendulum_is_never_captured(undamped):
    """c_t = 0: the pendulum keeps swinging irregularly with the slap, its peak angle
    ranging over more than 30 % from cycle to cycle, and is locked in at most 3 cycles of
    its run, each a chance near-repeat of two swings.

    Over 3000 other starts its largest peak angle was at least 1.52 times its smallest
    (1.6 or more in 99.9 %); 2860 had no locked cycle, 128 one, 10 two and 2 three (each
    further cycle about a tenth as likely: 4, about 1e-4)."""
    _, cycles = undamped
    rows = cycles[cycles["model"] == "3dof"]
    assert len(rows) > 20 and rows["gamma_peak"].max() > 1.3 * rows["gamma_peak"].min()
    assert rows["locked"].to_numpy(dtype=bool).sum() <= 3


def test_the_locked_column_is_the_lock_rule_of_the_table_s_own_peak_angles(captured, undamped):
    """``locked`` is kernels/lock.locked_cycles of the table's ``gamma_peak`` (the first
    LOCK_RUN - 1 cycles never locked); the 2-DOF piston has no pendulum: never locked,
    its pendulum columns null; the window's cycles give the metrics table's means."""
    for run, cycles in (captured, undamped):
        rows = cycles[cycles["model"] == "3dof"]
        locked = rows["locked"].to_numpy(dtype=bool)
        np.testing.assert_array_equal(locked, locked_cycles(rows["gamma_peak"].to_numpy(dtype=float)))
        assert not locked[: LOCK_RUN - 1].any()
        base = cycles[cycles["model"] == "2dof"]
        assert not base["locked"].to_numpy(dtype=bool).any() and base["gamma_peak"].isna().all()
        metrics = run.metrics.set_index("model")
        for model, group in cycles.groupby("model"):
            window = group[group["window"].to_numpy(dtype=bool)]
            assert len(window) == metrics.loc[model, "cycles"]
            assert window["cycle"].iloc[0] == metrics.loc[model, "warmup_used"]
            assert window["severity_top"].mean() == pytest.approx(metrics.loc[model, "severity_top"], rel=1e-12)
        window = rows[rows["window"].to_numpy(dtype=bool)]
        assert window["locked"].mean() == metrics.loc["3dof", "locked_share"]
        assert window["bore_margin"].min() == pytest.approx(metrics.loc["3dof", "bore_margin"], rel=1e-12)
