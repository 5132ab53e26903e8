"""`pistonnes run`: the single-design job writes its tables, with units, and figures."""

import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from pistonnes.analysis.estimates import IMPROVED
from pistonnes.model.layout import METRIC_NAMES

FIGURES = (
    "eccentricities.png",
    "accelerations.png",
    "motion.png",
    "hysteresis.png",
    "spectra.png",
    "drive.png",
    "cycles.png",
)


def test_run_writes_drive_history_metrics_cycles_and_figures(tmp_path):
    cfg = tmp_path / "short.toml"
    # a fixed warm-up (max_warmup_cycles = warmup_cycles): this test is about the files written
    cfg.write_text("[solver]\nwarmup_cycles = 1\nmax_warmup_cycles = 1\neval_cycles = 2\nhistory_stride = 2\n")
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "pistonnes", "run", str(cfg), "--out", str(out), "--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "severity_top" in proc.stdout and "improvement" in proc.stdout

    drive = pd.read_parquet(out / "drive.parquet")
    assert list(drive.columns) == ["t", "theta_deg", "omega", "alpha", "ydd", "tan_phi", "p", "F_G"]
    assert pq.read_schema(out / "drive.parquet").field("F_G").metadata[b"unit"] == b"N"

    history = pd.read_parquet(out / "history.parquet")
    assert set(history["model"]) == {"2dof", "3dof"}
    for col in (
        "t",
        "theta_deg",
        "e_t",
        "e_b",
        "beta",
        "gamma",
        "e_t_dd",
        "e_b_dd",
        "gamma_dd",
        "W_tT",
        "W_tA",
        "W_bT",
        "W_bA",
    ):
        assert col in history.columns, col
    per_model = history[history["model"] == "3dof"]
    assert np.allclose(np.diff(per_model["t"]), 2 * 5e-6), "history_stride keeps every 2nd step"
    assert history.loc[history["model"] == "2dof", "gamma"].isna().all()

    metrics = pd.read_parquet(out / "metrics.parquet")
    assert list(metrics["model"]) == ["2dof", "3dof"]
    for name in METRIC_NAMES:
        assert name in metrics and name + "_std" in metrics
    for col in ("bore_margin", "cycles", "status"):
        assert col in metrics
    for name in IMPROVED:
        for suffix in ("", "_se", "_significant"):
            assert "dV_" + name + suffix in metrics
    assert metrics["dV_severity_top"].isna().iloc[0] and not metrics["dV_severity_top"].isna().iloc[1]
    assert (metrics["cycles"] == 2).all() and (metrics["status"] == "ok").all()
    meta = pq.read_schema(out / "metrics.parquet").metadata
    assert b"pistonnes.config_hash" in meta and b"pistonnes.units" in meta

    cycles = pd.read_parquet(out / "cycles.parquet")
    assert list(cycles.groupby("model").size()) == [3, 3], "warm-up and window: 1 + 2 cycles each"
    for col in ("cycle", "window", "severity_top", "gamma_peak", "bore_margin", "locked"):
        assert col in cycles, col
    assert (
        cycles["window"].sum() == 4 and pq.read_schema(out / "cycles.parquet").field("locked").metadata[b"unit"] == b"1"
    )

    for name in FIGURES:
        path = out / "plots" / name
        assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


SHORT = "[solver]\nwarmup_cycles = 1\nmax_warmup_cycles = 1\neval_cycles = 2\nhistory_stride = 4\n"
TWO_PENDULUMS = (
    "\n[[absorber]]\nmass_ratio = 0.0625\nk_t = 60.0\nc_t = 0.01\n"
    "\n[[absorber]]\nmass_ratio = 0.0625\nk_t = 20.0\nk_l = 3.0\nc_t = 0.02\n"
)


def run_cli(tmp_path, name: str, text: str):
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(text)
    out = tmp_path / name
    proc = subprocess.run(
        [sys.executable, "-m", "pistonnes", "run", str(cfg), "--out", str(out), "--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    return proc, out


def test_run_takes_a_two_pendulum_config_and_writes_the_files_of_a_one_pendulum_run(tmp_path):
    """`pistonnes run` on two [[absorber]] tables (the model sweeps take) exits 0 and
    writes the files a one-pendulum run writes, tables and figures, with each
    pendulum's columns (gamma_1, gamma_2 ... numbered as layout.Model.column names
    them; null for the 2-DOF piston, a finite angle for the 4-DOF model) and prints
    each pendulum's metrics (issue 29 item 7)."""
    one, out_one = run_cli(tmp_path, "one", SHORT)
    two, out_two = run_cli(tmp_path, "two", SHORT + TWO_PENDULUMS)
    assert one.returncode == 0, one.stderr
    assert two.returncode == 0, two.stderr
    files = lambda out: sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())  # noqa: E731
    assert files(out_two) == files(out_one) and "plots/hysteresis.png" in files(out_two)
    for name in ("gamma_peak_1", "gamma_peak_2", "4dof"):
        assert name in two.stdout, name

    history = pd.read_parquet(out_two / "history.parquet")
    assert set(history["model"]) == {"2dof", "4dof"}
    absorber = history["model"] == "4dof"
    for j in (1, 2):
        for column in (f"gamma_{j}", f"gamma_d_{j}", f"gamma_dd_{j}"):
            assert history.loc[~absorber, column].isna().all(), column
            assert np.isfinite(history.loc[absorber, column]).all(), column
    assert not np.allclose(history.loc[absorber, "gamma_1"], history.loc[absorber, "gamma_2"])  # two own pendulums
    assert (
        "gamma" not in history
        and pq.read_schema(out_two / "history.parquet").field("gamma_2").metadata[b"unit"] == b"rad"
    )
    metrics = pd.read_parquet(out_two / "metrics.parquet")
    assert list(metrics["model"]) == ["2dof", "4dof"] and "gamma_peak" not in metrics
    for column in ("gamma_peak_1", "gamma_peak_2", "rel_angle_peak_2"):
        assert metrics[column].isna().iloc[0] and np.isfinite(metrics[column].iloc[1]), column
    assert np.isfinite(metrics["dV_severity_top"].iloc[1])
    cycles = pd.read_parquet(out_two / "cycles.parquet")
    assert "gamma_peak" not in cycles
    assert np.isfinite(cycles.loc[cycles["model"] == "4dof", ["gamma_peak_1", "gamma_peak_2"]]).all().all()
