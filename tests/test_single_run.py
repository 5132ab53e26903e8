"""`pistonnes run`'s per-cycle table (sweep.single.cycle_frame): each engine cycle's
metrics and whether the pendulum was locked into a periodic orbit (NES capture,
kernels/lock.py)."""

import numpy as np
import pytest

from pistonnes.config import Config
from pistonnes.kernels.lock import LOCK_RUN, locked_cycles
from pistonnes.sweep.single import cycle_frame, run_single


def _cycles(c_t: float):
    cfg = Config().replace(**{"speed.speed_rpm": 3000.0, "absorber.k_t": 50.0, "absorber.c_t": c_t})
    run = run_single(cfg, device="cpu", stride=1000)
    return run, cycle_frame(run)


@pytest.fixture(scope="module")
def captured():
    return _cycles(0.01)


@pytest.fixture(scope="module")
def undamped():
    return _cycles(0.0)


def test_a_lightly_damped_pendulum_locks_after_some_cycles_and_stays_locked(captured):
    """At 3000 rpm a pendulum with k_t = 50 N m/rad^3, c_t = 0.01 N m s/rad grows from
    rest and locks within 10-20 cycles: no cycle before the lock is locked, every one
    after it is, and so is every cycle of its evaluation window (locked_share 1)."""
    run, cycles = captured
    rows = cycles[cycles["model"] == "3dof"]
    locked = rows["locked"].to_numpy(dtype=bool)
    first = int(np.argmax(locked))
    assert locked.any() and 5 <= first <= 20, first
    assert not locked[:first].any() and locked[first:].all()
    assert rows.loc[rows["window"].to_numpy(dtype=bool), "locked"].all()
    assert run.metrics.set_index("model").loc["3dof", "locked_share"] == 1.0


def test_an_undamped_pendulum_is_never_locked(undamped):
    """c_t = 0: the pendulum keeps swinging irregularly with the slap; no cycle is locked."""
    _, cycles = undamped
    rows = cycles[cycles["model"] == "3dof"]
    assert len(rows) > 20 and rows["gamma_peak"].min() < 0.01 < rows["gamma_peak"].max()
    assert not rows["locked"].to_numpy(dtype=bool).any()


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
