"""`pistonnes best`: the best significant designs per speed, the design whose worst speed
is best, and the default design beside them; on synthetic tables whose answer is known
and on a real smoke sweep."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pistonnes.analysis.best import best_designs, best_from_folder, best_text
from pistonnes.errors import QueryError

ROOT = Path(__file__).resolve().parents[1]
AXES = [
    {"name": "speed.speed_rpm", "column": "speed_rpm", "kind": "drive", "sampled": False},
    {"name": "absorber.k_t", "column": "k_t", "kind": "absorber", "sampled": False},
    {"name": "absorber.c_t", "column": "c_t", "kind": "absorber", "sampled": False},
]
UNITS = {"speed_rpm": "rpm", "k_t": "N m/rad^3", "c_t": "N m s/rad"}
CONFIG = {"speed": {"speed_rpm": 3500.0}, "absorber": {"k_t": 65.0, "c_t": 0.01}}

# dV [%] per (k_t, c_t) at 3000 and 4000 rpm; se 1 % everywhere unless set below
DV = {
    (10.0, 0.0): (8.0, 1.0),  # best at 3000, poor at 4000
    (10.0, 0.01): (3.0, 3.0),  # worst speed 3: the robust design
    (30.0, 0.0): (1.0, 9.0),  # best at 4000
    (30.0, 0.01): (5.0, 2.0),  # at 3000 not significant (se 4 below)
    (65.0, 0.0): (2.5, 2.5),  # worst 2.5
    (65.0, 0.01): (-4.0, 6.0),  # the default design; failed at 4000 below
}


def table(dv=DV, se=None, failed=((65.0, 0.01, 4000.0),)) -> pd.DataFrame:
    rows = []
    for (k, c), values in dv.items():
        for speed, v in zip((3000.0, 4000.0), values, strict=True):
            s = (se or {}).get((k, c, speed), 1.0)
            rows.append({"speed_rpm": speed, "k_t": k, "c_t": c, "dV_severity_top": v, "dV_severity_top_se": s})
    df = pd.DataFrame(rows)
    df.loc[(df.k_t == 30.0) & (df.c_t == 0.01) & (df.speed_rpm == 3000.0), "dV_severity_top_se"] = 4.0
    df["status"] = "ok"
    for k, c, speed in failed:
        at = (df.k_t == k) & (df.c_t == c) & (df.speed_rpm == speed)
        df.loc[at, "status"] = "diverged"
        df.loc[at, ["dV_severity_top", "dV_severity_top_se"]] = np.nan
    sig = [
        None if np.isnan(v) else bool(abs(v) >= 2 * s)
        for v, s in zip(df.dV_severity_top, df.dV_severity_top_se, strict=True)
    ]
    df["dV_severity_top_significant"] = pd.array(sig, dtype="boolean")
    df["base_severity_top"] = np.where(df.speed_rpm == 3000.0, 800.0, 1200.0)
    df["base_severity_top_std"] = 30.0
    df["base_cycles"] = 9
    return df


def designs_at(best, speed):
    rows = best.best[best.best.speed_rpm == speed]
    return [(r.k_t, r.c_t) for r in rows.itertuples()]


def test_per_speed_the_best_significantly_better_designs_in_order():
    b = best_designs(table(), AXES, CONFIG, UNITS, n=2)
    # at 3000 rpm: (10, 0) 8 %, (30, 0.01) 5 % is not significant (se 4), next (10, 0.01) 3 %
    assert designs_at(b, 3000.0) == [(10.0, 0.0), (10.0, 0.01)]
    assert designs_at(b, 4000.0) == [(30.0, 0.0), (10.0, 0.01)]
    assert list(b.best["rank"]) == [1, 2, 1, 2]
    np.testing.assert_allclose(b.best["dV"], [8.0, 3.0, 9.0, 3.0])
    np.testing.assert_allclose(b.best["se"], [1.0, 1.0, 1.0, 1.0])


def test_the_robust_design_maximises_the_worst_speed_among_designs_ok_at_every_speed():
    """(65, 0.01) is failed at 4000 rpm: it is not a candidate whatever its 3000 rpm
    value. Of the rest, (10, 0.01) has the best worst speed, 3 %."""
    b = best_designs(table(), AXES, CONFIG, UNITS)
    assert b.n_complete == 5 and b.robust_reason == ""
    assert set(zip(b.robust.k_t, b.robust.c_t, strict=True)) == {(10.0, 0.01)}
    assert sorted(b.robust.dV) == [3.0, 3.0]
    better_if_ok = table(dv=DV | {(65.0, 0.01): (50.0, 50.0)})
    assert set(best_designs(better_if_ok, AXES, CONFIG, UNITS).robust.k_t) == {10.0}


def test_the_default_design_is_the_configs_where_the_sweep_ran_it_and_says_it_failed():
    b = best_designs(table(), AXES, CONFIG, UNITS)
    assert b.default_exact and b.default_design == {"k_t": 65.0, "c_t": 0.01}
    assert list(b.default.status) == ["ok", "diverged"] and b.default.dV.iloc[0] == -4.0
    text = best_text(b)
    assert "default design (k_t = 65 N m/rad³, c_t = 0.01 N m s/rad): -4.0 ± 1.0 %" in text
    assert "no value (diverged)" in text


def test_without_the_default_in_the_grid_the_nearest_design_stands_in_and_is_named_so():
    b = best_designs(table(), AXES, {"absorber": {"k_t": 25.0, "c_t": 0.012}}, UNITS)
    assert not b.default_exact
    assert set(zip(b.default.k_t, b.default.c_t, strict=True)) == {(30.0, 0.01)}
    assert "nearest to the default (k_t = 30 N m/rad³, c_t = 0.01 N m s/rad)" in best_text(b)


NEAREST = re.compile(r"^    nearest to the default \((k_t[^)]*)\)", re.MULTILINE)  # a line of one operating point


def test_one_answer_names_one_nearest_design_whatever_the_row_order_and_gaps():
    """Where the config's design was not run, one swept design stands in for it in the
    whole answer, at every operating point and in the summary lines: the nearest in
    units of each axis' span, of two equally near the one of smaller k_t (the rule of
    analysis.best._default), whatever order the dataset's rows come in; at a point where
    that design was not run, the answer says so and names no other (issue 29 item 7:
    k_t 60 at one speed and 65 at the next)."""
    midway = {"absorber": {"k_t": 47.5, "c_t": 0.01}}  # (30, 0.01) and (65, 0.01) equally near
    df = table(failed=())
    reordered = pd.concat([df[df.speed_rpm == 3000.0], df[df.speed_rpm == 4000.0].iloc[::-1]])
    gap = df[~((df.k_t == 30.0) & (df.c_t == 0.01) & (df.speed_rpm == 4000.0))]
    summary = "nearest to the default (k_t = 47.5, c_t = 0.01, not run): k_t = 30 N m/rad³, c_t = 0.01 N m s/rad: "
    for rows in (reordered, gap, df):
        b = best_designs(rows, AXES, midway, UNITS)
        assert not b.default_exact and set(zip(b.default.k_t, b.default.c_t, strict=True)) == {(30.0, 0.01)}
        text = best_text(b)
        assert set(NEAREST.findall(text)) == {"k_t = 30 N m/rad³, c_t = 0.01 N m s/rad"}, text  # at each speed
        assert text.count("nearest to the default (k_t = 30") == 2 and summary in text
        assert summary in best_text(b, short=True)
    b = best_designs(gap, AXES, midway, UNITS)
    assert list(b.default.status) == ["ok", "not run"]
    assert "no value at engine speed = 4000 rpm (not run)" in best_text(b)


def test_the_text_uses_display_names_units_and_plain_numbers():
    text = best_text(best_designs(table(), AXES, CONFIG, UNITS))
    assert "severity at the skirt top" in text and "engine speed = 3000 rpm" in text
    assert "2-DOF baseline S_t = 800 ± 10 m/s²" in text
    assert "k_t = 10 N m/rad³, c_t = 0.01 N m s/rad: worst +3.0 ± 1.0 %" in text
    for raw in ("np.float64", "nan", "None", "speed_rpm", "severity_top"):
        assert raw not in text, raw


def test_no_significant_design_and_no_design_at_every_point_are_said_plainly():
    dv = {(k, c): (-1.0, -1.0) for k in (10.0, 30.0) for c in (0.0, 0.01)}
    b = best_designs(table(dv=dv, failed=()), AXES, CONFIG, UNITS)
    assert b.best.empty and "no design is significantly better here" in best_text(b)
    sampled = table(failed=())
    sampled.loc[sampled.speed_rpm == 4000.0, "k_t"] += 0.5  # other samples at the other speed
    axes = [AXES[0], dict(AXES[1], sampled=True), AXES[2]]
    b = best_designs(sampled, axes, CONFIG, UNITS)
    assert b.robust.empty and "no design was run and ok at every operating point (sampled designs" in best_text(b)


def test_bad_requests_are_one_line_errors():
    with pytest.raises(QueryError, match=r"^metric 'loudness': expected one of severity_top, "):
        best_designs(table(), AXES, CONFIG, UNITS, metric="loudness")
    with pytest.raises(QueryError, match=r"^n = 0: expected an integer >= 1"):
        best_designs(table(), AXES, CONFIG, UNITS, n=0)
    no_absorber = table().drop(columns=[c for c in table().columns if c.startswith("dV_")])
    with pytest.raises(QueryError, match="without the absorber"):
        best_designs(no_absorber, AXES, CONFIG, UNITS)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("best") / "smoke"
    proc = subprocess.run(
        [sys.executable, "-m", "pistonnes", "sweep", str(ROOT / "configs" / "smoke.toml"), "--out", str(out)]
        + ["--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_on_a_real_sweep_the_answer_follows_from_the_dataset(smoke):
    """Recomputed by hand from the Parquet rows: per speed the top significant ok
    designs, and the robust design's worst speed."""
    out, _ = smoke
    b = best_from_folder(out, n=2)
    df = pd.read_parquet(out / "designs")
    ok = df[(df.status == "ok") & df.dV_severity_top.notna()]
    design = ["k_t", "c_t", "mass_ratio"]
    for speed, g in ok.groupby("speed_rpm"):
        good = g[g.dV_severity_top_significant.fillna(False) & (g.dV_severity_top > 0)]
        want = good.sort_values("dV_severity_top", ascending=False).head(2)
        got = b.best[b.best.speed_rpm == speed]
        assert len(got) == len(want), speed  # none where no design is significantly better over its starts
        np.testing.assert_allclose(got.dV.to_numpy(dtype=float), want.dV_severity_top.to_numpy(dtype=float))
    worst = ok.groupby(design).filter(lambda g: len(g) == 2).groupby(design)["dV_severity_top"].min()
    assert b.robust.dV.min() == pytest.approx(worst.max())
    assert b.default_exact and set(b.default.k_t) == {65.0} and set(b.default.mass_ratio) == {0.125}


def test_the_command_prints_the_answer_and_the_sweep_prints_its_top_lines(smoke):
    out, sweep_stdout = smoke
    assert "best designs for severity at the skirt top" in sweep_stdout
    assert "best at every one of the 2 operating points" in sweep_stdout
    assert f"pistonnes best {out}" in sweep_stdout
    proc = subprocess.run(
        [sys.executable, "-m", "pistonnes", "best", str(out), "--metric", "energy", "--n", "1"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "energy transferred to the liner" in proc.stdout and proc.stdout.count("    1. ") <= 2
    bad = subprocess.run(
        [sys.executable, "-m", "pistonnes", "best", str(out), "--metric", "loudness"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode == 2 and bad.stderr.strip().splitlines()[-1].startswith("pistonnes: error: metric 'loudness'")


def random_table(seed: int) -> pd.DataFrame:
    """Three speeds x a 6 x 5 design grid with values on a coarse lattice (so that ties
    happen), a few failed or missing designs, nulls where there is no value."""
    rng = np.random.default_rng(seed)
    s, k, c = (
        a.ravel() for a in np.meshgrid([3000.0, 3500.0, 4000.0], np.arange(6) * 10.0, np.arange(5) / 100, indexing="ij")
    )
    df = pd.DataFrame({"speed_rpm": s, "k_t": k, "c_t": c})
    df["dV_severity_top"] = rng.integers(-4, 8, len(df)) * 1.0
    df["dV_severity_top_se"] = rng.choice([0.5, 1.0, 4.0], len(df))
    df["status"] = rng.choice(["ok"] * 8 + ["diverged", "unsettled"], len(df))
    df.loc[df.status != "ok", ["dV_severity_top", "dV_severity_top_se"]] = np.nan
    sig = np.abs(df.dV_severity_top) >= 2 * df.dV_severity_top_se
    df["dV_severity_top_significant"] = pd.array(np.where(df.status == "ok", sig, pd.NA), dtype="boolean")
    df["base_severity_top"] = df.speed_rpm / 3.0
    df["base_severity_top_std"] = 30.0
    df["base_cycles"] = 9
    return df.drop(index=rng.choice(len(df), 4, replace=False)).reset_index(drop=True)  # designs not run


def reference(df: pd.DataFrame, n: int):
    """The answer computed the plain pandas way over the whole table (as pistonnes did
    before the answer was vectorised): the best n, the robust design, the default's rows."""
    ok = df[(df.status == "ok") & df.dV_severity_top.notna()]
    better = ok[ok.dV_severity_top_significant.fillna(False) & (ok.dV_severity_top > 0)]
    ordered = better.sort_values(["dV_severity_top", "k_t", "c_t"], ascending=[False, True, True], kind="stable")
    top = (
        ordered.groupby("speed_rpm")
        .head(n)
        .sort_values(["speed_rpm", "dV_severity_top"], ascending=[True, False], kind="stable")
    )
    n_points = df.speed_rpm.nunique()
    complete = ok.groupby(["k_t", "c_t"]).filter(lambda g: len(g) == n_points)
    per = complete.groupby(["k_t", "c_t"])["dV_severity_top"].agg(["min", "mean"]).reset_index()
    pick = per.sort_values(["min", "mean", "k_t", "c_t"], ascending=[False, False, True, True]).iloc[0]
    span_k, span_c = np.ptp(df.k_t), np.ptp(df.c_t)
    grid = df[["k_t", "c_t"]].drop_duplicates()
    grid["distance"] = ((grid.k_t - 65.0) / span_k) ** 2 + ((grid.c_t - 0.01) / span_c) ** 2
    near = grid.sort_values(["distance", "k_t", "c_t"]).iloc[0]  # one design, the same at every speed
    speeds = pd.DataFrame({"speed_rpm": np.sort(df.speed_rpm.unique())})
    default = speeds.merge(df[(df.k_t == near.k_t) & (df.c_t == near.c_t)], on="speed_rpm", how="left")
    default = default.assign(k_t=near.k_t, c_t=near.c_t, status=default.status.fillna("not run"))
    return top, (pick.k_t, pick.c_t, len(per)), default


@pytest.mark.parametrize("seed", range(6))
def test_the_vectorised_answer_is_the_plain_one_on_tables_with_ties_failures_and_gaps(seed, tmp_path):
    """The same answer from the table in memory and from a dataset of three files read
    column by column, and both as the plain pandas computation gives it: the top 3 in
    order (ties by design), the robust design and its count, the default's rows (one
    design, "not run" at a speed where it is missing)."""
    from tests.test_plots_sweep import write_dataset

    df = random_table(seed)
    write_dataset(tmp_path, df, CONFIG, parts=3, axes=AXES, units=UNITS)
    top, (k, c, n_complete), default = reference(df, 3)
    for b in (best_designs(df, AXES, CONFIG, UNITS, n=3), best_from_folder(tmp_path, n=3)):
        np.testing.assert_array_equal(
            b.best[["speed_rpm", "k_t", "c_t", "dV"]].to_numpy(),
            top[["speed_rpm", "k_t", "c_t", "dV_severity_top"]].to_numpy(),
        )
        assert b.n_complete == n_complete
        if n_complete:
            assert set(zip(b.robust.k_t, b.robust.c_t, strict=True)) == {(k, c)} and len(b.robust) == 3
        np.testing.assert_array_equal(
            b.default[["speed_rpm", "k_t", "c_t"]].to_numpy(), default[["speed_rpm", "k_t", "c_t"]].to_numpy()
        )
        assert list(b.default.status) == list(default.status)
        np.testing.assert_allclose(b.baseline["value"], [1000.0, 3500.0 / 3, 4000.0 / 3])


def test_a_parameter_is_shown_with_the_digits_that_write_it_never_as_another_value():
    """μ = 0.125 beside μ = 0.25: rounded to two significant digits it read 0.12 in the
    design lines (a value another sweep may hold) while the default's line said 0.125;
    a value that a few digits write exactly is shown in full, the same in every line."""
    df = table()
    df["mass_ratio"] = np.where(df.pop("c_t") == 0.0, 0.125, 0.25)
    mass_ratio = {"name": "absorber.mass_ratio", "column": "mass_ratio", "kind": "absorber", "sampled": False}
    config = {"speed": {"speed_rpm": 3500.0}, "absorber": {"k_t": 65.0, "mass_ratio": 0.125}}
    b = best_designs(df, [*AXES[:2], mass_ratio], config, UNITS | {"mass_ratio": "1"}, n=2)
    text = best_text(b)
    assert b.default_exact and "default design (k_t = 65 N m/rad³, μ = 0.125): +2.5" in text
    assert set(re.findall(r"μ = [0-9.]+", text)) == {"μ = 0.125", "μ = 0.25"}, text
