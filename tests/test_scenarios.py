"""Scenarios: uncertain parameters sampled from distributions, crossed with every design,
each sample an operating point with its own 2-DOF baseline (pistonnes.config.scenarios)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import pistonnes
from pistonnes.config.scenarios import ScenarioSpec
from pistonnes.model.layout import BASELINE, ONE_PENDULUM
from pistonnes.solver.runner import Batch, design_row, integrate
from pistonnes.solver.single import operating_point
from pistonnes.sweep.grid import parse_sweep

SMALL = """
[solver]
warmup_cycles = 1
max_warmup_cycles = 1
eval_cycles = 2
replicates = 1  # MODEL.md's start, which the tests integrate alone (replicates: tests/test_replicates.py)
"""

SCENARIOS = """
[sweep.scenarios]
n = 3
seed = 2
m_pis = { distribution = "uniform", start = 0.19, stop = 0.34 }
I_pis = { distribution = "normal", mean = 2.2e-4, std = 3e-5, start = 1.5e-4, stop = 3e-4 }
gamma0 = { distribution = "triangular", start = -0.2, mode = 0.0, stop = 0.2 }
"""


@pytest.mark.statistical
def test_distributions_have_their_means_and_stay_in_bounds(start_seed):
    """Uniform mean (a+b)/2, triangular (a+c+b)/3, truncated normal near its mean (the
    bounds cut it symmetrically), 4000 samples drawn from the statistical tests' seed:
    sample means within 4 standard errors, all in bounds.

    Each z = (mean - truth) / (std / sqrt(4000)) of bounded draws is a standard normal
    to well under a percent (the central limit theorem at n = 4000): |z| >= 4 has
    probability 6.3e-5, 1.9e-4 for the three. The normal cut at +-2.5 sigma has std
    0.9546 sigma, and the std of 4000 of its draws scatters by 0.0096 sigma (its kurtosis
    2.62): 0.9 and 1.0 sigma lie 5.7 and 4.7 of those away (probabilities 7e-9 and
    1.2e-6), a false alarm below 1e-3 in all."""
    spec = ScenarioSpec.parse(
        {
            "n": 4000,
            "seed": start_seed,
            "m_pis": {"distribution": "uniform", "start": 0.19, "stop": 0.34},
            "a": {"distribution": "triangular", "start": 0.015, "mode": 0.018, "stop": 0.03},
            "I_pis": {"distribution": "normal", "mean": 2.25e-4, "std": 3e-5, "start": 1.5e-4, "stop": 3e-4},
        }
    )
    t = spec.table()
    for column, lo, hi, mean in (
        ("m_pis", 0.19, 0.34, 0.265),
        ("a", 0.015, 0.03, (0.015 + 0.018 + 0.03) / 3),
        ("I_pis", 1.5e-4, 3e-4, 2.25e-4),
    ):
        v = t[column]
        assert v.min() >= lo and v.max() <= hi
        z = (v.mean() - mean) / (v.std() / np.sqrt(len(v)))
        assert abs(z) < 4, (column, z)
    # a normal truncated at +-2.5 sigma keeps about 98.8 % of its mass: the std shrinks a little
    assert 0.9 * 3e-5 < t["I_pis"].std() < 3e-5


def test_samples_do_not_depend_on_which_are_drawn_together():
    spec = ScenarioSpec.parse({"n": 50, "seed": 7, "L": {"start": 0.03, "stop": 0.05}})
    whole = spec.values(np.arange(50))["piston.L"]
    for subset in ([3, 7, 8], [49], [10, 11, 12, 40, 2]):
        np.testing.assert_array_equal(spec.values(np.array(subset))["piston.L"], whole[subset])
    other = ScenarioSpec.parse({"n": 50, "seed": 8, "L": {"start": 0.03, "stop": 0.05}})
    assert not np.allclose(other.values(np.arange(50))["piston.L"], whole)


def test_a_scenario_is_an_operating_point_with_its_own_baseline(tmp_path):
    """Each scenario sample gets one 2-DOF baseline per grid point, shared by the designs
    there, and that baseline is the 2-DOF piston with the sample's parameters (the same
    numbers as integrating that config alone); a design at a scenario starts its
    pendulum at the scenario's gamma0."""
    text = SMALL + "[sweep]\nspeed_rpm = [3000.0, 4000.0]\nk_t = [20.0, 65.0]\n" + SCENARIOS
    cfg = pistonnes.load_config(text)
    r = pistonnes.run_sweep(cfg, tmp_path / "a", device="cpu", chunk_size=5)
    assert (r.n_designs, r.n_ops) == (12, 6)
    df = pistonnes.read_sweep(tmp_path / "a")
    base = pd.read_parquet(tmp_path / "a" / "baselines.parquet")
    assert df.attrs["units"]["m_pis"] == "kg" and df.attrs["units"]["gamma0"] == "rad"
    assert sorted(base["scenario"]) == [0, 0, 1, 1, 2, 2]
    # designs at one (speed, scenario) share its baseline; the scenario's values are the same at both speeds
    for _, g in df.groupby(["speed_rpm", "scenario"]):
        assert g["op_id"].nunique() == 1 and g["base_severity_top"].nunique() == 1
    assert df.groupby("scenario")["m_pis"].nunique().eq(1).all()
    # pistonnes best judges a design at every (speed, scenario); the maps, one value a cell, decline
    from pistonnes.analysis.best import best_from_folder
    from pistonnes.plots.sweep import draw_from_folder

    assert best_from_folder(tmp_path / "a").n_points == 6
    drawn = draw_from_folder(tmp_path / "a")
    assert drawn.paths == [] and "per scenario" in drawn.reason
    # the same dataset from another chunking
    pistonnes.run_sweep(cfg, tmp_path / "b", device="cpu", chunk_size=12)
    pd.testing.assert_frame_equal(df, pistonnes.read_sweep(tmp_path / "b"))
    # one scenario's baseline and design, integrated alone with its parameters
    row = df.iloc[7]
    one = cfg.replace(
        **{
            "speed.speed_rpm": row["speed_rpm"],
            "absorber.k_t": row["k_t"],
            "piston.m_pis": row["m_pis"],
            "piston.I_pis": row["I_pis"],
        }
    )
    from pistonnes.drive.tables import build_drive

    drive = build_drive(operating_point(one), one.solver.dt, one.solver.max_cycles)
    initial = np.zeros((1, 6))
    initial[0, 2] = row["gamma0"]
    batch = Batch(design_row(one)[None, :], np.zeros(1, np.int64), (drive,), initial)
    two = integrate(batch, one.solver, BASELINE, "cpu")
    three = integrate(batch, one.solver, ONE_PENDULUM, "cpu")
    assert two.stats[0, 0] == pytest.approx(row["base_severity_top"], rel=1e-6)
    assert three.stats[0, 0] == pytest.approx(row["severity_top"], rel=1e-6)
    # and a zero initial angle gives another trajectory: gamma0 did reach the kernel
    batch0 = Batch(design_row(one)[None, :], np.zeros(1, np.int64), (drive,))
    assert integrate(batch0, one.solver, ONE_PENDULUM, "cpu").stats[0, 0] != pytest.approx(
        row["severity_top"], rel=1e-6
    )


def test_scenarios_multiply_the_design_count_and_check_their_bounds():
    cfg = pistonnes.load_config(SMALL + "[sweep]\nk_t = [20.0, 65.0]\n" + SCENARIOS)
    grid = parse_sweep(cfg)
    assert grid.size == 6 and grid.n_ops == 3 and grid.n_drives == 3  # m_pis changes the drive
    only_angle = pistonnes.load_config(
        SMALL + "[sweep]\nk_t = [20.0]\n[sweep.scenarios]\nn = 4\ngamma0 = {start = -0.1, stop = 0.1}\n"
    )
    assert parse_sweep(only_angle).n_ops == 1  # the initial angle leaves the baseline alone
