"""Impact criteria (MODEL.md §6): the in-kernel cycle statistics against the same
criteria computed afterwards from the recorded history in plain numpy; failed designs
are flagged and never become numbers; metric memory does not grow with the steps."""

import numpy as np
import pandas as pd
import pytest

from pistonnes.layout import METRIC_NAMES, S_STEPS
from pistonnes.statistics import improvement_columns, metric_columns

from .helpers import column, engine_drive, params_dict, run
from .reference.metrics_numpy import cycle_statistics, per_cycle_metrics


@pytest.mark.parametrize("absorber", [False, True], ids=["2dof", "3dof"])
def test_in_kernel_metrics_match_numpy_on_the_recorded_history(absorber):
    """Severity, impacts, contacts, energy, slap energy, peak force, pendulum angles and
    bore margin, accumulated step by step on the device, equal the same definitions
    applied to the full recorded history afterwards (means and stds over 3 cycles)."""
    drive = engine_drive(n_cycles=4)
    p = params_dict(k_t=40.0, c_t=0.015)
    res = run(p, drive, absorber, stride=1, warmup=1)
    h = res.history[0]
    hist = {k: column(h, k) for k in ("e_t", "e_b", "gamma", "e_t_d", "e_b_d", "e_t_dd", "e_b_dd")}
    hist["W_t"] = column(h, "W_tT") + column(h, "W_tA")
    hist["W_b"] = column(h, "W_bT") + column(h, "W_bA")
    geometry = dict(L=p["L"], a=p["a"], L_t=p["L_t"], C_p=p["C_p"], bore=p["bore"]) if absorber else None
    per_cycle = per_cycle_metrics(hist, drive.cycle_start, p["clearance"], p["m_pis"] + p["m_pin"], drive.dt, geometry)
    want = cycle_statistics(per_cycle, 1)
    got = metric_columns(res.stats, res.flags, absorber).iloc[0]
    assert got["cycles"] == 3 and got["status"] == "ok"
    assert want["impacts_top"][0] > 2 and want["energy"][0] > 0  # the criteria are exercised
    for name in METRIC_NAMES:
        if name not in want:
            assert not absorber and name in ("gamma_peak", "rel_angle_peak")
            assert np.isnan(got[name])
            continue
        mean, std = want[name]
        assert got[name] == pytest.approx(mean, rel=1e-10, abs=1e-300), name
        assert got[name + "_std"] == pytest.approx(std, rel=1e-8, abs=1e-12 * abs(mean)), name
    if absorber:
        assert got["bore_margin"] == pytest.approx(want["bore_margin"][0], rel=1e-12)
    else:
        assert np.isnan(got["bore_margin"])


def test_diverging_design_is_flagged_and_never_becomes_a_number(tmp_path):
    """A pendulum with negative damping pumps energy until the state is no longer finite,
    and an absurdly stiff spring defeats the corrector: in a batch of healthy designs
    both are flagged, carry null metrics and null improvements (never zeros), and their
    neighbours' results are bit-identical to a run without them."""
    import pyarrow.parquet as pq

    from pistonnes.io.parquet import write_frame
    from pistonnes.sweep.runner import Batch, integrate

    from .helpers import params_array, solver

    drive = engine_drive(n_cycles=3)
    healthy = [params_dict(k_t=k, c_t=0.01) for k in (20.0, 50.0, 80.0)]
    bad = [params_dict(c_t=-2.0), params_dict(k_l=1e13, c_t=0.0)]
    designs = [healthy[0], bad[0], healthy[1], bad[1], healthy[2]]
    s = solver(warmup_cycles=1, eval_cycles=2)
    mixed = integrate(Batch(params_array(*designs), np.zeros(5, int), (drive,)), s, True, "cpu")
    clean = integrate(Batch(params_array(*healthy), np.zeros(3, int), (drive,)), s, True, "cpu")
    np.testing.assert_array_equal(mixed.stats[[0, 2, 4]], clean.stats)

    table = metric_columns(mixed.stats, mixed.flags, True)
    base = integrate(Batch(params_array(params_dict()), np.zeros(1, int), (drive,)), s, False, "cpu")
    base_rows = metric_columns(base.stats, base.flags, False).iloc[[0] * 5].reset_index(drop=True)
    table = table.join(improvement_columns(table, base_rows))
    assert list(table["status"].astype(str)) == ["ok", "diverged", "ok", "diverged", "ok"]
    for i in (1, 3):
        row = table.iloc[i]
        assert all(np.isnan(row[m]) for m in METRIC_NAMES)
        assert np.isnan(row["dV_severity_top"]) and row["dV_severity_top_significant"] is pd.NA

    write_frame(table, tmp_path / "t.parquet")
    back = pq.read_table(tmp_path / "t.parquet")
    for name in ("severity_top", "energy", "dV_severity_top", "dV_energy", "dV_energy_significant"):
        col = back.column(name)
        assert col.null_count >= 2, name
        values = col.to_pylist()
        assert values[1] is None and values[3] is None, name
    assert all(np.isfinite(table[m].iloc[[0, 2, 4]]).all() for m in METRIC_NAMES)


def test_metric_memory_does_not_grow_with_the_number_of_steps():
    """Two runs of different lengths (2 and 8 cycles) use one workspace: the same device
    allocation holds the statistics of both, and gives the same values as fresh runs."""
    from pistonnes.sweep.runner import Batch, Workspace, integrate

    from .helpers import params_array, solver

    designs = [params_dict(k_t=k) for k in (30.0, 60.0, 90.0)]
    ws = Workspace(len(designs), "cpu")
    size, stats_ptr = ws.nbytes, ws.stats.ptr
    results = []
    for cycles in (2, 8):
        drive = engine_drive(n_cycles=cycles)
        batch = Batch(params_array(*designs), np.zeros(3, int), (drive,))
        s = solver(warmup_cycles=1, eval_cycles=cycles - 1)
        shared = integrate(batch, s, True, "cpu", workspace=ws)
        fresh = integrate(batch, s, True, "cpu")
        np.testing.assert_array_equal(shared.stats, fresh.stats)
        results.append(shared)
        assert ws.nbytes == size and ws.stats.ptr == stats_ptr
    assert results[0].stats.shape == results[1].stats.shape
    assert results[1].stats[0, S_STEPS] > 3.5 * results[0].stats[0, S_STEPS]  # four times the steps
