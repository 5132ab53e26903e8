"""Impact criteria (MODEL.md §6): the in-kernel cycle statistics against the same
criteria computed afterwards from the recorded history in plain numpy; failed designs
are flagged and never become numbers; metric memory does not grow with the steps."""

import numpy as np
import pandas as pd
import pytest

from pistonnes.analysis.estimates import improvement_columns, metric_columns
from pistonnes.model.layout import BASELINE, METRIC_NAMES, ONE_PENDULUM, S_STEPS, SERIES, SERIES_BYTES, pendulums
from pistonnes.model.metrics import SUM, owned_by, table

from .helpers import column, engine_drive, params_dict, pendulum_design, run
from .reference.metrics_numpy import per_cycle_metrics

SUMS = {m.name for m in table() if m.accumulation == SUM}  # float64 while the cycle runs, rounded once
PENDULUM = {m.name for m in owned_by("pendulum")}  # zero in the baseline's series, null in its table


@pytest.mark.parametrize("model", [BASELINE, ONE_PENDULUM], ids=["2dof", "3dof"])
def test_in_kernel_metrics_match_numpy_on_the_recorded_history(model):
    """Severity, impacts, contacts, energy, slap energy, peak force, pendulum angles and
    pendulum excursion, accumulated step by step on the device and written once a cycle
    to the per-cycle series (float32), equal the same definitions applied to the full
    recorded history afterwards, cycle by cycle: maxima and counts exactly (the float32
    of the exact value), the energy sums to float32 rounding of a float64 sum (2 ulp).
    The window's means and stds are those of the series over the window (3 cycles after
    1 warm-up cycle, a fixed warm-up here)."""
    drive = engine_drive(n_cycles=4)
    p = params_dict(k_t=40.0, c_t=0.015)
    res = run(p, drive, model, stride=1, warmup=1, keep_series=True)
    absorber = model.absorbers > 0
    h = res.history[0]
    hist = {k: column(h, k) for k in ("e_t", "e_b", "gamma", "e_t_d", "e_b_d", "e_t_dd", "e_b_dd")}
    hist["W_t"] = column(h, "W_tT") + column(h, "W_tA")
    hist["W_b"] = column(h, "W_bT") + column(h, "W_bA")
    geometry = dict(L=p["L"], a=p["a"], L_t=p["L_t"], C_p=p["C_p"], bore=p["bore"]) if absorber else None
    per_cycle = per_cycle_metrics(hist, drive.cycle_start, p["clearance"], p["m_pis"] + p["m_pin"], drive.dt, geometry)
    series = res.series[0]
    assert series.shape == (4, len(SERIES))
    assert per_cycle["impacts_top"][1:].min() > 2 and per_cycle["energy"].min() > 0  # the criteria are exercised
    for name in METRIC_NAMES:
        got = series[:, SERIES.index(name)]
        if name not in per_cycle:
            assert not absorber and name in PENDULUM
            assert (got == 0).all()
            continue
        want = np.asarray(per_cycle[name], dtype=np.float32)
        if name in SUMS:
            np.testing.assert_allclose(got, want, rtol=2.4e-7, atol=0, err_msg=name)
        else:
            np.testing.assert_array_equal(got, want, err_msg=name)
    if absorber:
        np.testing.assert_array_equal(
            0.5 * p["bore"] - series[:, SERIES.index("excursion")].astype(float), per_cycle["bore_margin"]
        )

    table = metric_columns(res.stats, res.flags, model).iloc[0]
    assert table["cycles"] == 3 and table["warmup_used"] == 1 and table["status"] == "ok"
    window = series[1:].astype(np.float64)
    for name in METRIC_NAMES:
        if not absorber and name in PENDULUM:
            assert np.isnan(table[name])
            continue
        x = window[:, SERIES.index(name)]
        assert table[name] == pytest.approx(x.mean(), rel=1e-12, abs=1e-300), name
        assert table[name + "_std"] == pytest.approx(x.std(ddof=1), rel=1e-9, abs=1e-12 * abs(x.mean())), name


def test_diverging_design_is_flagged_and_never_becomes_a_number(tmp_path):
    """A pendulum with negative damping pumps energy until the state is no longer finite,
    and an absurdly stiff spring defeats the corrector: in a batch of healthy designs
    both are flagged, carry null metrics and null improvements (never zeros), and their
    neighbours' results are bit-identical to a run without them."""
    import pyarrow.parquet as pq

    from pistonnes.io.parquet import write_frame
    from pistonnes.solver.runner import Batch, integrate

    from .helpers import params_array, solver

    drive = engine_drive(n_cycles=3)
    healthy = [params_dict(k_t=k, c_t=0.01) for k in (20.0, 50.0, 80.0)]
    bad = [params_dict(c_t=-2.0), params_dict(k_l=1e13, c_t=0.0)]
    designs = [healthy[0], bad[0], healthy[1], bad[1], healthy[2]]
    s = solver(warmup_cycles=1, eval_cycles=2)
    mixed = integrate(Batch(params_array(*designs), np.zeros(5, int), (drive,)), s, ONE_PENDULUM, "cpu")
    clean = integrate(Batch(params_array(*healthy), np.zeros(3, int), (drive,)), s, ONE_PENDULUM, "cpu")
    np.testing.assert_array_equal(mixed.stats[[0, 2, 4]], clean.stats)

    table = metric_columns(mixed.stats, mixed.flags, ONE_PENDULUM)
    base = integrate(Batch(params_array(params_dict()), np.zeros(1, int), (drive,)), s, BASELINE, "cpu")
    base_rows = metric_columns(base.stats, base.flags, BASELINE).iloc[[0] * 5].reset_index(drop=True)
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
    """Device memory is O(designs x cycles), never O(steps): two runs of three cycles
    whose cycles take 4,200 and 2,100 rpm's steps (twice as many) share one workspace
    untouched, with the values of fresh runs; and each extra cycle of series a workspace
    holds costs SERIES_BYTES a design."""
    from pistonnes.config import Config
    from pistonnes.drive.tables import OperatingPoint, build_drive
    from pistonnes.solver.runner import Batch, Workspace, integrate

    from .helpers import params_array, solver

    designs = [params_dict(k_t=k) for k in (30.0, 60.0, 90.0)]
    ws = Workspace(len(designs), "cpu", cycles=3)
    size, stats_ptr = ws.nbytes, ws.stats.ptr
    results = []
    for rpm in (4200.0, 2100.0):
        cfg = Config().replace(**{"speed.speed_rpm": rpm})
        drive = build_drive(OperatingPoint.from_config(cfg), cfg.solver.dt, 3)
        batch = Batch(params_array(*designs), np.zeros(3, int), (drive,))
        s = solver(warmup_cycles=1, eval_cycles=2)
        shared = integrate(batch, s, ONE_PENDULUM, "cpu", workspace=ws)
        fresh = integrate(batch, s, ONE_PENDULUM, "cpu")
        np.testing.assert_array_equal(shared.stats, fresh.stats)
        results.append(shared)
        assert ws.nbytes == size and ws.stats.ptr == stats_ptr
    assert results[1].stats[0, S_STEPS] > 1.9 * results[0].stats[0, S_STEPS]  # twice the steps
    assert Workspace(len(designs), "cpu", cycles=13).nbytes - size == 10 * len(designs) * SERIES_BYTES


def test_in_kernel_metrics_of_two_pendulums_match_numpy_on_the_recorded_history():
    """With two pendulums of different lengths and springs, each pendulum's peak angle
    and peak angle to the piston are its own, and the bore margin is the smallest over
    both pendulum masses: the kernel's per-cycle series equal these definitions applied
    to the recorded history of both angles, cycle by cycle (the float32 of the exact
    maxima), as the piston's metrics do; and the pendulum swinging wider (the second,
    released at 0.5 rad) sets the margin alone."""
    model = pendulums(2)
    drive = engine_drive(n_cycles=3)
    p = params_dict()
    pends = [dict(k_t=40.0, c_t=0.015, L_t=0.03), dict(mass_ratio=0.05, k_t=15.0, c_t=0.005, L_t=0.045)]
    start = [0.0, 0.0, 0.05, 0.5, 0.0, 0.0, 0.0, 0.0]  # the second pendulum released at 0.5 rad
    res = run(pendulum_design(model, p, *pends), drive, model, initial=start, stride=1, warmup=1, keep_series=True)
    h = res.history[0]
    keys = ("e_t", "e_b", "gamma_1", "gamma_2", "e_t_d", "e_b_d", "e_t_dd", "e_b_dd")
    hist = {k: column(h, k, model) for k in keys}
    hist["W_t"] = column(h, "W_tT", model) + column(h, "W_tA", model)
    hist["W_b"] = column(h, "W_bT", model) + column(h, "W_bA", model)
    geometry = dict(L=p["L"], a=p["a"], L_t=[q["L_t"] for q in pends], C_p=p["C_p"], bore=p["bore"])
    per_cycle = per_cycle_metrics(hist, drive.cycle_start, p["clearance"], p["m_pis"] + p["m_pin"], drive.dt, geometry)
    series = res.series[0]
    assert series.shape == (3, model.n_series)
    for name in model.metric_names:
        got = series[:, model.series_column(name)]
        want = np.asarray(per_cycle[name], dtype=np.float32)
        if name in SUMS:
            np.testing.assert_allclose(got, want, rtol=2.4e-7, atol=0, err_msg=name)
        else:
            np.testing.assert_array_equal(got, want, err_msg=name)
    assert not np.array_equal(
        series[:, model.series_column("gamma_peak_1")], series[:, model.series_column("gamma_peak_2")]
    )
    margin = 0.5 * p["bore"] - series[:, model.series_column("excursion")].astype(float)
    np.testing.assert_array_equal(margin, per_cycle["bore_margin"])
    # the second pendulum's mass reaches farther from the axis: it alone sets the margin
    alone = {**hist, "gamma": hist["gamma_2"]}
    longer = per_cycle_metrics(alone, drive.cycle_start, p["clearance"], 1.0, drive.dt, {**geometry, "L_t": 0.045})
    np.testing.assert_array_equal(margin, longer["bore_margin"])
    table = metric_columns(res.stats, res.flags, model).iloc[0]
    assert table["bore_margin"] == pytest.approx(margin[1:].min(), rel=1e-12)
    for name in ("gamma_peak_1", "rel_angle_peak_1", "gamma_peak_2", "rel_angle_peak_2"):
        assert table[name] == pytest.approx(series[1:, model.series_column(name)].astype(float).mean(), rel=1e-12)
