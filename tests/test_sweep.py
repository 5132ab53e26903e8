"""`pistonnes sweep` end to end on the CPU: the CI smoke sweep's dataset, its readers,
its baselines, its plots; refusal and resumption in a results folder."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from pistonnes.analysis.estimates import IMPROVED, PENDULUM_ONLY, t_factor
from pistonnes.model.layout import METRIC_NAMES

ROOT = Path(__file__).resolve().parents[1]


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "pistonnes", *args], capture_output=True, text=True, timeout=900, **kw)


def read_designs(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "designs").sort_values("design_id").reset_index(drop=True)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory, start_seed):
    """The CI smoke sweep, its starts drawn from the statistical tests' seed."""
    here = tmp_path_factory.mktemp("smoke")
    config = here / "smoke.toml"
    text = (ROOT / "configs" / "smoke.toml").read_text()
    config.write_text(text.replace("[solver]\n", f"[solver]\nstart_seed = {start_seed}\n", 1))
    out = here / "out"
    proc = cli("sweep", str(config), "--out", str(out), "--device", "cpu")
    assert proc.returncode == 0, proc.stderr
    return out, proc


def test_smoke_sweep_has_one_row_per_design_and_every_column(smoke):
    out, proc = smoke
    df = read_designs(out)
    assert len(df) == 36 and list(df["design_id"]) == list(range(36))
    for col in ("speed_rpm", "k_t", "c_t", "mass_ratio"):
        assert df[col].dtype == np.float64
    for name in METRIC_NAMES:
        assert name in df and name + "_std" in df
        # the 2-DOF baseline has no pendulum
        assert ("base_" + name in df) == (name not in PENDULUM_ONLY)
    for name in IMPROVED:
        for suffix in ("", "_se", "_significant"):
            assert "dV_" + name + suffix in df
    assert {"status", "cycles", "bore_margin", "op_id", "base_status", "replicates"} <= set(df.columns)
    k = df.attrs.get("config", {}).get("solver", {}).get("replicates") or int(df["replicates"].iloc[0])
    assert (df["replicates"] == k).all() and (df["cycles"] == 2 * k).all()  # two evaluation cycles a replicate
    assert "36 designs" in proc.stdout and "designs/" in proc.stdout


def test_dataset_reads_as_one_table_in_pandas_polars_duckdb_with_units(smoke):
    import duckdb  # both are in the [test] extra: a missing reader fails this test
    import polars as pl

    out, _ = smoke
    pdf = pd.read_parquet(out / "designs")
    lf = pl.scan_parquet(str(out / "designs" / "*.parquet")).collect()
    con = duckdb.connect()
    ddf = con.execute(f"SELECT * FROM read_parquet('{out}/designs/*.parquet') ORDER BY design_id").df()
    assert len(pdf) == len(lf) == len(ddf) == 36
    assert lf.schema["k_t"] == pl.Float64 and str(ddf["speed_rpm"].dtype) == "float64"
    np.testing.assert_allclose(np.sort(lf["severity_top"].to_numpy()), np.sort(pdf["severity_top"].to_numpy()))
    first = sorted((out / "designs").glob("*.parquet"))[0]
    schema = pq.read_schema(first)
    assert schema.field("k_t").metadata[b"unit"] == b"N m/rad^3"
    assert schema.field("speed_rpm").metadata[b"unit"] == b"rpm"
    assert schema.field("severity_top").metadata[b"unit"] == b"m/s^2"
    meta = schema.metadata
    for key in (
        b"pistonnes.config",
        b"pistonnes.config_hash",
        b"pistonnes.pistonnes_version",
        b"pistonnes.warp_version",
        b"pistonnes.device",
        b"pistonnes.precision",
        b"pistonnes.units",
        b"pistonnes.tuning",
    ):
        assert key in meta, key
    assert json.loads(meta[b"pistonnes.units"])["dV_energy"] == "%"
    # the default tuning, and what it is on the CPU
    tuning = json.loads(meta[b"pistonnes.tuning"])
    assert tuning["spec"] == "" and tuning["device_kind"] == "cpu"
    assert tuning["resolved"]["accept"] == "branch" and tuning["resolved"]["streams"] == 1
    assert json.loads((out / "manifest.json").read_text())["tuning"] == tuning


def test_baselines_one_row_per_operating_point_and_consistent(smoke):
    out, _ = smoke
    df = read_designs(out)
    base = pd.read_parquet(out / "baselines.parquet")
    assert len(base) == 2 and sorted(base["speed_rpm"]) == [3000.0, 4000.0]
    merged = df.merge(base, on="op_id", suffixes=("", "_b"))
    assert (merged["speed_rpm"] == merged["speed_rpm_b"]).all()
    for name in ("severity_top", "energy"):
        np.testing.assert_array_equal(merged["base_" + name], merged[name + "_b"])


@pytest.mark.statistical
def test_vanishing_absorber_matches_its_baseline_within_its_standard_error(smoke):
    """A 1e-3 mass ratio pendulum without damping leaves the piston's cycle statistics
    unchanged (MODEL.md §7 item 5): over its 6 designs (3 stiffnesses x 2 speeds) the
    improvement over the baseline, z = dV / se (paired by replicate), averages to zero
    within 3.6 standard deviations, for severity top and bottom and energy.

    Each z is a Student t with k - 1 = 7 degrees of freedom (variance 7 / 5); the designs
    at one speed share their baseline, so at worst their z's move together and the mean
    rests on the 2 speeds alone: standard deviation sqrt(1.4 / 2) = 0.84, and 3.6 of them
    is a false-alarm probability of 3e-4 per metric, 1e-3 for the three, on any
    realisation. (With c_t = 0.01-0.02 N m s/rad even this pendulum is not vanishing: its
    damper, between the piston and a mass that barely follows the impacts' tilt
    accelerations, takes 2-5 % of the energy the skirt sends into the liner.)"""
    out, _ = smoke
    df = read_designs(out)
    tiny = df[(df["mass_ratio"] == 1e-3) & (df["c_t"] == 0.0) & (df["status"] == "ok")]
    assert len(tiny) >= 5 and tiny["speed_rpm"].nunique() == 2
    k = int(tiny["replicates"].iloc[0])
    assert k >= 5, "the bound needs the t's variance (k - 1) / (k - 3)"
    spread = np.sqrt((k - 1) / (k - 3) / tiny["speed_rpm"].nunique())
    for name in ("severity_top", "severity_bottom", "energy"):
        z = tiny["dV_" + name] / tiny["dV_" + name + "_se"]
        assert abs(z.mean()) < 3.6 * spread, (name, z.to_numpy())


def test_improvements_follow_from_the_severity_columns(smoke):
    out, _ = smoke
    df = read_designs(out)
    ok = df["status"] == "ok"
    for name in IMPROVED:
        want = 100 * (df["base_" + name] - df[name]) / df["base_" + name]
        np.testing.assert_allclose(df.loc[ok, "dV_" + name], want[ok], rtol=1e-12)
        assert df.loc[~ok, "dV_" + name].isna().all()
    sig = df.loc[ok, "dV_severity_top_significant"].astype(bool)
    factor = t_factor(int(df["replicates"].iloc[0]) - 1)  # a Student t's 2 sigma: k - 1 degrees of freedom
    assert (sig == (df.loc[ok, "dV_severity_top"].abs() >= factor * df.loc[ok, "dV_severity_top_se"])).all()


def test_plots_are_drawn_and_redrawn_from_the_dataset_alone(smoke, tmp_path):
    out, _ = smoke
    pngs = sorted((out / "plots").glob("*.png"))
    assert len(pngs) >= 2
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "designs").symlink_to(out / "designs")
    proc = cli("plot", str(copy))
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (copy / "plots").glob("*.png")) == [p.name for p in pngs]


def test_same_config_again_reports_complete_other_config_refuses(smoke, tmp_path):
    out, _ = smoke
    again = cli("sweep", str(ROOT / "configs" / "smoke.toml"), "--out", str(out), "--device", "cpu")
    assert again.returncode == 0 and "already holds" in again.stdout
    other = tmp_path / "other.toml"
    other.write_text((ROOT / "configs" / "smoke.toml").read_text().replace("eval_cycles = 2", "eval_cycles = 3"))
    before = sorted(p.name for p in (out / "designs").iterdir())
    proc = cli("sweep", str(other), "--out", str(out), "--device", "cpu")
    assert proc.returncode == 2
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("pistonnes: error:")]
    assert errors == [
        f"pistonnes: error: --out {str(out)!r} holds results computed with [solver] eval_cycles = 2; this config has 3: expected the same setting, or another --out"
    ]
    assert sorted(p.name for p in (out / "designs").iterdir()) == before


def slow_smoke(tmp_path, cycles=40) -> Path:
    cfg = tmp_path / "slow.toml"
    cfg.write_text((ROOT / "configs" / "smoke.toml").read_text().replace("eval_cycles = 2", f"eval_cycles = {cycles}"))
    return cfg


def test_killed_sweep_resumes_to_the_uninterrupted_dataset(tmp_path):
    """SIGKILL a real sweep process after some chunks have landed, resume it: the
    dataset equals, value for value, an uninterrupted run with another chunk size."""
    cfg = slow_smoke(tmp_path)
    full = tmp_path / "full"
    assert cli("sweep", str(cfg), "--out", str(full), "--device", "cpu", "--chunk-size", "7", "--quiet").returncode == 0

    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pistonnes",
            "sweep",
            str(cfg),
            "--out",
            str(out),
            "--device",
            "cpu",
            "--chunk-size",
            "1",
            "--workers",
            "1",
            "--quiet",
        ]
    )
    manifest = out / "manifest.json"
    deadline = time.time() + 300
    while time.time() < deadline:
        if manifest.exists():
            try:
                m = json.loads(manifest.read_text())
            except json.JSONDecodeError:
                m = {}
            if len(m.get("chunks", {})) >= 5:
                break
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    m = json.loads(manifest.read_text())
    assert not m["complete"] and 5 <= len(m["chunks"]) < 36
    refused = cli("sweep", str(cfg), "--out", str(out), "--device", "cpu")
    assert refused.returncode == 2 and "--resume" in refused.stderr
    resumed = cli("sweep", str(cfg), "--out", str(out), "--device", "cpu", "--resume")
    assert resumed.returncode == 0, resumed.stderr
    a, b = read_designs(full), read_designs(out)
    pd.testing.assert_frame_equal(a, b)


def test_significance_reads_back_as_a_nullable_boolean_that_masks(smoke, tmp_path):
    """pd.read_parquet gives dV_*_significant pandas' nullable boolean dtype (null where
    a design has no value), so a frame can be masked by it directly."""
    out, _ = smoke
    df = pd.read_parquet(out / "designs")
    for name in IMPROVED:
        assert str(df["dV_" + name + "_significant"].dtype) == "boolean", name
    picked = df[df.dV_severity_top_significant]
    assert len(picked) == int(df.dV_severity_top_significant.sum()) > 0
    assert (picked.dV_severity_top.abs() >= 2 * picked.dV_severity_top_se).all()
    assert len(df[df.dV_severity_top_significant.fillna(False)]) == len(picked)
    # a null (no value) reads back as null, and masks as not selected
    from pistonnes.io.parquet import write_frame

    frame = pd.DataFrame({"x": [1.0, 2.0, 3.0], "flag": pd.array([True, None, False], dtype="boolean")})
    write_frame(frame, tmp_path / "t.parquet")
    back = pd.read_parquet(tmp_path / "t.parquet")
    assert str(back.flag.dtype) == "boolean" and back.flag.isna().tolist() == [False, True, False]
    assert back[back.flag].x.tolist() == [1.0]
