"""Replicates (pistonnes.solver.starts, statistics.replicate_summary): every design and
baseline from k independent starts in the same lockstep batch, a design's value the mean
over them, its standard error from their spread, and every replicate's row kept."""

import threading

import duckdb
import numpy as np
import pandas as pd
import polars as pl
import pytest

import pistonnes
from pistonnes.analysis.estimates import STATUSES, replicate_improvements, replicate_summary, t_factor
from pistonnes.config import Config
from pistonnes.drive.tables import OperatingPoint, build_drive
from pistonnes.errors import SweepCancelled
from pistonnes.model.layout import ONE_PENDULUM, P
from pistonnes.solver.runner import Batch, design_row, integrate
from pistonnes.solver.starts import start_draws

CONFIG = """\
[solver]
replicates = 3
start_seed = 7
warmup_cycles = 1
max_warmup_cycles = 1
eval_cycles = 3

[sweep]
speed_rpm = [3000.0, 4000.0]
k_t = [20.0, 110.0]
c_t = [0.0, 0.01]

[plots]
maps = []
"""


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("replicates") / "sweep"
    pistonnes.run_sweep(pistonnes.load_config(CONFIG), out, device="cpu", chunk_size=3, workers=2)
    return out


def test_each_replicate_is_the_design_integrated_alone_from_its_start(sweep):
    """A replicate is a row of the batch: replicate r of a design equals, bit for bit, the
    design integrated alone from start r (the clearance times the drawn fractions, the
    pendulum at the drawn angle, at rest), and its baseline's replicate r shares that start."""
    cfg = pistonnes.load_config(CONFIG)
    reps = pd.read_parquet(sweep / "replicates").sort_values(["design_id", "replicate"], ignore_index=True)
    base_reps = pd.read_parquet(sweep / "baseline_replicates.parquet")
    designs = pistonnes.read_sweep(sweep)
    row = designs[(designs["speed_rpm"] == 4000.0) & (designs["k_t"] == 110.0) & (designs["c_t"] == 0.01)].iloc[0]
    draws = start_draws(3, 7, 0)
    c = cfg.piston.clearance
    at = cfg.replace(**{"speed.speed_rpm": 4000.0})
    s = at.solver
    drive = build_drive(OperatingPoint.from_config(at), s.dt, s.max_cycles)
    params = design_row(at)
    params[P["k_t"]], params[P["c_t"]] = 110.0, 0.01
    for r in range(3):
        initial = np.array([[draws[r, 0] * c, draws[r, 1] * c, draws[r, 2] * s.start_angle, 0.0, 0.0, 0.0]])
        alone = integrate(Batch(params[None, :], np.zeros(1, np.int64), (drive,), initial), s, ONE_PENDULUM, "cpu")
        mine = reps[(reps["design_id"] == row["design_id"]) & (reps["replicate"] == r)].iloc[0]
        from pistonnes.analysis.estimates import metric_columns

        want = metric_columns(alone.stats, alone.flags, ONE_PENDULUM).iloc[0]
        for m in ("severity_top", "energy", "gamma_peak", "severity_top_se"):
            assert mine[m] == want[m], (r, m)
        assert (mine["start_e_t"], mine["start_e_b"]) == (initial[0, 0], initial[0, 1])
        base = base_reps[(base_reps["op_id"] == row["op_id"]) & (base_reps["replicate"] == r)].iloc[0]
        assert (base["start_e_t"], base["start_e_b"]) == (initial[0, 0], initial[0, 1])


def test_a_design_row_is_the_summary_of_its_replicates(sweep):
    """The designs table holds, per design, the mean over its replicates, the spread
    between them as <metric>_sd_starts, the count and the capture probability; the three
    starts give three different trajectories (a start matters)."""
    designs = pistonnes.read_sweep(sweep)
    reps = pd.read_parquet(sweep / "replicates")
    assert len(reps) == 3 * len(designs) and (designs["replicates"] == 3).all()
    for _, row in designs.iterrows():
        mine = reps[reps["design_id"] == row["design_id"]]
        assert row["severity_top"] == pytest.approx(mine["severity_top"].mean(), rel=1e-12)
        assert row["severity_top_sd_starts"] == pytest.approx(mine["severity_top"].std(ddof=1), rel=1e-12)
        assert row["capture_probability"] == pytest.approx(mine["locked_end"].astype(float).mean())
        assert mine["severity_top"].nunique() == 3
        assert row["severity_top_se"] == pytest.approx(row["severity_top_sd_starts"] / np.sqrt(3), rel=1e-12)


def test_the_dataset_does_not_depend_on_chunking_and_resumes_to_the_same(sweep, tmp_path):
    """Another chunk size, and a run cancelled after one chunk then resumed, give the same
    designs, replicates and baselines, value for value."""
    cfg = pistonnes.load_config(CONFIG)
    other = tmp_path / "other"
    pistonnes.run_sweep(cfg, other, device="cpu", chunk_size=5, workers=1)
    cancel = threading.Event()

    def stop(p):
        if p.chunks_done >= 1:
            cancel.set()

    resumed = tmp_path / "resumed"
    with pytest.raises(SweepCancelled):
        pistonnes.run_sweep(cfg, resumed, device="cpu", chunk_size=2, workers=1, progress=stop, cancel=cancel)
    pistonnes.run_sweep(cfg, resumed, device="cpu", resume=True)
    want = pistonnes.read_sweep(sweep)
    want_reps = pd.read_parquet(sweep / "replicates").sort_values(["design_id", "replicate"], ignore_index=True)
    for folder in (other, resumed):
        pd.testing.assert_frame_equal(pistonnes.read_sweep(folder), want, check_like=True)
        reps = pd.read_parquet(folder / "replicates").sort_values(["design_id", "replicate"], ignore_index=True)
        pd.testing.assert_frame_equal(reps, want_reps)
        pd.testing.assert_frame_equal(
            pd.read_parquet(folder / "baseline_replicates.parquet"),
            pd.read_parquet(sweep / "baseline_replicates.parquet"),
        )


def test_the_replicates_table_reads_in_polars_and_duckdb_with_its_units(sweep):
    reps = pl.read_parquet(str(sweep / "replicates" / "*.parquet"))
    n = duckdb.sql(f"select count(*) from read_parquet('{sweep / 'replicates'}/*.parquet')").fetchall()[0][0]
    assert n == reps.height == 3 * len(pistonnes.read_sweep(sweep))
    assert {"design_id", "replicate", "start_e_t", "start_gamma", "locked_end", "dV_severity_top"} <= set(reps.columns)
    import pyarrow.parquet as pq

    meta = pq.read_schema(next((sweep / "replicates").glob("*.parquet")))
    assert meta.field("start_e_t").metadata[b"unit"] == b"m"
    assert pistonnes.read_sweep(sweep).attrs["config"]["solver"]["replicates"] == 3


def _synthetic(rng, n, k, tau, within):
    """n designs of k replicates whose means scatter by tau between starts and by
    ``within`` inside a window (the reported within-window se): rows as metric_columns."""
    truth = 100.0 + rng.normal(0.0, 5.0, n)
    starts = rng.normal(0.0, tau, (n, k))
    means = truth[:, None] + starts + rng.normal(0.0, within, (n, k))
    rows = {}
    for name in ("severity_top",):
        rows[name] = means.ravel()
        rows[name + "_se"] = np.full(n * k, within) * np.sqrt(rng.chisquare(60, n * k) / 60)
        rows[name + "_std"] = np.full(n * k, within * 3.0)
    return truth, rows


def _rows(rows: dict, n: int, k: int) -> pd.DataFrame:
    frame = {}
    for name in ONE_PENDULUM.metric_names:
        for suffix in ("", "_se", "_std"):
            frame[name + suffix] = rows.get(name + suffix, np.ones(n * k))
    frame.update(
        bore_margin=np.ones(n * k),
        stationary=pd.array(np.ones(n * k, bool), dtype="boolean"),
        warmup_used=np.full(n * k, 13),
        cycles=np.full(n * k, 10),
        iterations_per_step=np.ones(n * k),
        locked_share=np.zeros(n * k),
        locked_end=pd.array(np.zeros(n * k, bool), dtype="boolean"),
        maxiter_steps=np.zeros(n * k, np.int64),
        bracketed_steps=np.zeros(n * k, np.int64),
        status=pd.Categorical.from_codes(np.zeros(n * k, np.int8), categories=STATUSES),
    )
    return pd.DataFrame(frame)


@pytest.mark.statistical
@pytest.mark.parametrize("tau", [0.0, 2.0, 8.0])
def test_the_standard_error_over_starts_is_calibrated_whether_or_not_starts_matter(tau, start_seed):
    """z = (mean - truth) / se over 8,000 synthetic designs of k = 8 replicates, whether
    the starts add nothing (tau = 0), add as much as, or 4x the within-window scatter: the
    spread between independent replicates makes z a Student t with k - 1 = 7 degrees of
    freedom, so rms z = sqrt(7 / 5) = 1.183 and |z| >= t_factor(7) = 2.43 in 4.55 % of
    designs (as |z| >= 2 for a known variance), which ``significant`` uses. The bands are
    4 or more standard deviations of those statistics over 8,000 designs wide (0.0135 for
    the rms, 0.0023 for the share): a false-alarm probability below 1e-3 on any draw."""
    rng = np.random.default_rng([11, start_seed])
    n, k, within = 8000, 8, 2.0
    truth, rows = _synthetic(rng, n, k, tau, within)
    design, _ = replicate_summary(_rows(rows, n, k), k, ONE_PENDULUM)
    z = (design["severity_top"].to_numpy() - truth) / design["severity_top_se"].to_numpy()
    assert abs(np.sqrt(np.mean(z**2)) - np.sqrt((k - 1) / (k - 3))) <= 0.06, np.sqrt(np.mean(z**2))
    assert abs(np.mean(np.abs(z) >= t_factor(k - 1)) - 0.0455) <= 0.01


def test_the_t_factor_is_student_s_quantile_of_two_sigma():
    """t_factor(dof) is the two-sided 4.55 % point of Student's t (scipy's, an independent
    implementation), to 0.2 %, and 2 for one run (a known-variance mean)."""
    from scipy import stats

    for dof in (1, 2, 3, 5, 7, 15, 63):
        assert t_factor(dof) == pytest.approx(stats.t.ppf(0.5 + 0.5 * 0.9544997, dof), rel=2e-3)
    assert t_factor(0) == 2.0


def test_a_flagged_replicate_flags_its_design():
    """A design with one diverged, outside-bore or unsettled start is not ok: its status is
    the most serious of its replicates', never averaged into an ok row."""
    n, k = 4, 3
    rows = _rows({}, n, k)
    codes = np.zeros(n * k, np.int8)
    codes[1] = STATUSES.index("unsettled")
    codes[4], codes[5] = STATUSES.index("outside_bore"), STATUSES.index("diverged")
    codes[7] = STATUSES.index("not_converged")
    rows["status"] = pd.Categorical.from_codes(codes, categories=STATUSES)
    design, _ = replicate_summary(rows, k, ONE_PENDULUM)
    assert design["status"].astype(str).tolist() == ["unsettled", "diverged", "not_converged", "ok"]


@pytest.mark.statistical
def test_the_paired_improvement_uses_the_shared_starts(start_seed):
    """Where a design and its baseline move together from start to start (replicate r of
    both shares start r), the paired difference cancels that shared part: the paired
    standard error of dV is below the unpaired one, and dV is 100 (V2 - V3) / V2 of the means."""
    rng = np.random.default_rng([5, start_seed])
    n, k = 200, 8
    shared = rng.normal(0.0, 10.0, (n, k))
    v2 = 100.0 + shared + rng.normal(0.0, 1.0, (n, k))
    v3 = 90.0 + 0.9 * shared + rng.normal(0.0, 1.0, (n, k))
    rows3, rows2 = _rows({"severity_top": v3.ravel()}, n, k), _rows({"severity_top": v2.ravel()}, n, k)
    for r in (rows3, rows2):
        r["severity_top_se"] = 1.0
    d3, _ = replicate_summary(rows3, k, ONE_PENDULUM)
    d2, _ = replicate_summary(rows2, k, ONE_PENDULUM)
    imp = replicate_improvements(d3, d2, rows3, rows2, k)
    want = 100.0 * (v2.mean(axis=1) - v3.mean(axis=1)) / v2.mean(axis=1)
    np.testing.assert_allclose(imp["dV_severity_top"], want, rtol=1e-12)
    unpaired = 100.0 * np.sqrt(
        (d3["severity_top_se"] / d2["severity_top"]) ** 2
        + (d3["severity_top"] * d2["severity_top_se"] / d2["severity_top"] ** 2) ** 2
    )
    assert (imp["dV_severity_top_se"] < 0.5 * unpaired).mean() > 0.95


def test_replicates_is_checked_in_one_line():
    with pytest.raises(pistonnes.ConfigError, match=r"\[solver\] replicates = 0: expected an integer from 1 to 64"):
        Config().replace(**{"solver.replicates": 0})
