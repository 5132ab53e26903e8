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
