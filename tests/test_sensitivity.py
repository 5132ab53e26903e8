"""mode = 'sobol' sweeps and pistonnes analyze sobol: Saltelli's points as operating
points, indices with bootstrap intervals, and what the physics fixes (the pendulum's
length cannot move the 2-DOF baseline)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd

import pistonnes
from pistonnes.studies.sensitivity import sobol_from_folder
from pistonnes.sweep.grid import parse_sweep

SOBOL = """
[solver]
warmup_cycles = 1
max_warmup_cycles = 1
eval_cycles = 3
[sweep]
mode = "sobol"
n = 4
seed = 1
m_pis = { start = 0.19, stop = 0.34 }
I_pis = { start = 1.5e-4, stop = 3e-4 }
L_t = { start = 0.04, stop = 0.06 }
"""


def test_saltelli_points_are_operating_points_and_the_pendulum_length_leaves_the_baseline_alone(tmp_path):
    from SALib.sample import sobol

    cfg = pistonnes.load_config(SOBOL)
    grid = parse_sweep(cfg)
    assert grid.size == 4 * (3 + 2) and grid.n_ops == 20 and grid.n_drives == 20  # m_pis moves the drive
    problem = {
        "num_vars": 3,
        "names": ["m_pis", "I_pis", "L_t"],
        "bounds": [[0.19, 0.34], [1.5e-4, 3e-4], [0.04, 0.06]],
    }
    expected = sobol.sample(problem, 4, calc_second_order=False, scramble=True, seed=1)
    pistonnes.run_sweep(cfg, tmp_path / "s", device="cpu", chunk_size=7)
    df = pistonnes.read_sweep(tmp_path / "s")
    np.testing.assert_array_equal(df[["m_pis", "I_pis", "L_t"]].to_numpy(), expected)
    base = pd.read_parquet(tmp_path / "s" / "baselines.parquet")
    assert len(base) == 20 and "L_t" not in base  # the baseline's point has no pendulum
    r = sobol_from_folder(tmp_path / "s", "base_severity_top", resamples=100)
    t = r.table.set_index("input")
    # the 2-DOF piston has no pendulum: L_t cannot explain any of its variance
    assert t.loc["L_t", "S1"] == 0.0 and t.loc["L_t", "ST"] == 0.0
    assert t.loc["m_pis", "ST"] != 0.0 and np.all(t["ST_conf"] >= 0)
    assert (tmp_path / "s" / "sobol-base_severity_top.parquet").exists()
    assert (tmp_path / "s" / "plots" / "sobol-base_severity_top.png").stat().st_size > 0
    # the command line prints the indices
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "pistonnes",
            "analyze",
            "sobol",
            str(tmp_path / "s"),
            "--metric",
            "dV_severity_top",
            "--resamples",
            "50",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert "4 of 4 base samples complete" in p.stdout and "L_t: S1 =" in p.stdout


def test_analyze_refuses_what_it_cannot_analyse(tmp_path):
    cfg = pistonnes.load_config(
        "[solver]\nwarmup_cycles = 1\nmax_warmup_cycles = 1\neval_cycles = 2\n[sweep]\nk_t = [20.0, 65.0]\n"
    )
    pistonnes.run_sweep(cfg, tmp_path / "g", device="cpu")
    for argv, words in (
        (["analyze", "sobol", str(tmp_path / "g")], ["mode = 'grid'", "mode = 'sobol'"]),
        (["analyze", "sobol", str(tmp_path / "nothing")], ["nothing", "does not exist"]),
    ):
        p = subprocess.run([sys.executable, "-m", "pistonnes", *argv], capture_output=True, text=True, timeout=120)
        lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
        assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("pistonnes: error:"), p.stderr
        for w in words:
            assert w in lines[0], (w, lines[0])
