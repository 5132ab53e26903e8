"""pistonnes optimize: the evaluator (one population x scenarios a launch, through the
sweep's tables), fresh cycles and the selection bias they remove, the CMA-ES and NSGA-II
runs and their files, and bad [optimize] sections."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import pistonnes
from pistonnes.optimize.evaluate import ScenarioEvaluator
from pistonnes.optimize.run import run_optimize, score
from pistonnes.optimize.spec import load_optimize, parse_optimize

SMALL = """
[solver]
warmup_cycles = 1
max_warmup_cycles = 1
eval_cycles = 3
"""

OPTIMIZE = """
[optimize]
method = "cmaes"
objectives = ["worst:dV_severity_top"]
generations = 2
population = 4
seed = 1
reevaluate = 2
[optimize.variables]
k_t = { start = 10.0, stop = 110.0 }
c_t = { start = 0.005, stop = 0.045 }
[optimize.scenarios]
speed_rpm = [3000.0, 4200.0]
n = 2
seed = 3
m_pis = { distribution = "uniform", start = 0.19, stop = 0.34 }
"""


@pytest.mark.parametrize("replicates", [1, 3])
def test_a_population_at_every_scenario_matches_the_sweep_of_the_same_designs(tmp_path, replicates):
    """The evaluator's rows are the sweep's: the same designs swept over the same
    scenarios by run_sweep give the same numbers, and each scenario's baseline runs once;
    with k = 3 replicates too (each improvement paired with its baseline's replicates)."""
    solver = SMALL + f"replicates = {replicates}\nstart_seed = 7\n"
    cfg = pistonnes.load_config(solver + "[sweep]\nspeed_rpm = [3000.0, 4200.0]\nk_t = [20.0, 80.0]\n" + SCENARIO_TEXT)
    pistonnes.run_sweep(cfg, tmp_path / "s", device="cpu")
    swept = pistonnes.read_sweep(tmp_path / "s")
    scen = cfg.with_sweep(_without_k_t(cfg.sweep))
    ev = ScenarioEvaluator(scen, ["absorber.k_t"], device="cpu")
    try:
        rows = ev.evaluate({"absorber.k_t": np.array([20.0, 80.0])})
        assert ev.baseline_runs == 4 and ev.evaluations == 8  # 2 speeds x 2 samples; 2 designs x 4
        ev.evaluate({"absorber.k_t": np.array([50.0])})
        assert ev.baseline_runs == 4  # baselines are kept for later populations
    finally:
        ev.close()
    for _, r in rows.iterrows():
        s = swept[
            (swept["speed_rpm"] == r["speed_rpm"]) & (swept["k_t"] == r["k_t"]) & (swept["scenario"] == r["scenario"])
        ]
        assert len(s) == 1
        for c in ("severity_top", "base_severity_top", "dV_severity_top", "dV_severity_top_se", "m_pis"):
            assert s[c].iloc[0] == pytest.approx(r[c], rel=1e-9), c
        assert s["replicates"].iloc[0] == r["replicates"] == replicates


SCENARIO_TEXT = """
[sweep.scenarios]
n = 2
seed = 3
m_pis = { distribution = "uniform", start = 0.19, stop = 0.34 }
"""


def _without_k_t(spec):
    from pistonnes.config.sweep import SweepSpec

    return SweepSpec(tuple(a for a in spec.axes if a.column != "k_t"), scenarios=spec.scenarios)


@pytest.mark.statistical
def test_fresh_cycles_remove_the_selection_bias_and_their_errors_are_calibrated(start_seed):
    """Statistics: 40 random designs, 2 speeds, the default replicates and warm-up rule.
    (1) Two independent re-evaluations (fresh sets 1 and 2) of each design's mean
    improvement agree: z = (r1 - r2) / sqrt(se1^2 + se2^2) has rms within 0.5-1.45 (each
    z about a Student t with 14 degrees of freedom, whose square has mean 1.17 and
    variance 2.6: over 30-40 designs the rms lies in that band but for a probability below
    1e-3). (2) The 6 designs that look best in the search's evaluation (set 0) are judged
    on fresh starts without its selection bias: set 1 against set 2 of the same 6 shows
    no difference (within 3.3 standard errors of their mean: a false alarm below 1e-3).
    How large the bias of the picks' search values is depends on how their true values
    spread against the noise; docs/robust_design.md shows it where it matters."""
    cfg = pistonnes.load_config(f"[solver]\nstart_seed = {start_seed}\n[sweep]\nspeed_rpm = [3400.0, 4000.0]\n")
    spec = parse_optimize(
        {
            "objectives": ["mean:dV_severity_top"],
            "variables": {"k_t": {"start": 10.0, "stop": 110.0}, "c_t": {"start": 0.01, "stop": 0.045}},
            "scenarios": {"speed_rpm": [3400.0, 4000.0]},
        },
        cfg,
    )
    ev = ScenarioEvaluator(spec.scenario_config(cfg), ["absorber.k_t", "absorber.c_t"], device="cpu")
    rng = np.random.default_rng(4 + start_seed)
    designs = {"absorber.k_t": rng.uniform(10, 110, 40), "absorber.c_t": rng.uniform(0.01, 0.045, 40)}
    try:
        s = [score(ev.evaluate(designs, replicate=r), spec, ev, seed=r) for r in (0, 1, 2)]
    finally:
        ev.close()
    name = "mean:dV_severity_top"
    both = s[0]["feasible"] & s[1]["feasible"] & s[2]["feasible"]
    assert both.sum() >= 30, both.sum()  # the rest unsettled or outside the bore somewhere: infeasible
    z = (s[1][name] - s[2][name]) / np.hypot(s[1][name + "_se"], s[2][name + "_se"])
    rms = float(np.sqrt(np.mean(z[both] ** 2)))
    assert 0.5 < rms < 1.45, rms
    top = s[0][name].where(both).nlargest(6).index
    check = s[1][name][top] - s[2][name][top]
    check_se = np.sqrt(np.sum(s[1][name + "_se"][top] ** 2 + s[2][name + "_se"][top] ** 2)) / len(top)
    assert abs(check.mean()) < 3.3 * check_se, (check.mean(), check_se)


def test_cmaes_writes_every_evaluation_and_reports_the_re_evaluated_pick(tmp_path):
    path = tmp_path / "opt.toml"
    path.write_text(SMALL + OPTIMIZE)
    cfg, spec = load_optimize(path)
    r = run_optimize(cfg, spec, tmp_path / "out", device="cpu", log=lambda *a: None)
    files = sorted(p.name for p in (tmp_path / "out" / "evaluations").iterdir())
    assert files == [
        "generation-0000.parquet",
        "generation-0001.parquet",
        "reevaluation-1.parquet",
        "reevaluation-2.parquet",
    ]
    g0 = pd.read_parquet(tmp_path / "out" / "evaluations" / "generation-0000.parquet")
    assert len(g0) == 4 * 4 and set(g0["scenario_id"]) == {0, 1, 2, 3}
    assert {"generation", "design", "scenario_id", "k_t", "c_t", "speed_rpm", "m_pis", "dV_severity_top"} <= set(g0)
    meta = pq.read_schema(tmp_path / "out" / "designs.parquet").metadata
    for key in (
        b"pistonnes.config",
        b"pistonnes.optimize",
        b"pistonnes.device",
        b"pistonnes.tuning",
        b"pistonnes.versions",
    ):
        assert key in meta
    designs = pd.read_parquet(tmp_path / "out" / "designs.parquet")
    assert len(designs) == 8 and designs["generation"].tolist() == [0] * 4 + [1] * 4
    # the pick: best by replicate 1, its reported number is replicate 2's
    cand = pd.read_parquet(tmp_path / "out" / "candidates.parquet")
    assert len(cand) == 2
    k = int(np.argmax(cand["r1_worst:dV_severity_top"]))
    assert r.best["value"] == pytest.approx(cand["r2_worst:dV_severity_top"].iloc[k])
    assert r.evaluations == r.search_evaluations + 2 * 2 * 4
    assert (tmp_path / "out" / "plots" / "convergence.png").stat().st_size > 0
    assert "re-evaluated on fresh cycles" in r.summary
    # a second run into the same folder is refused, nothing overwritten
    with pytest.raises(pistonnes.OutputError, match="holds an optimisation already"):
        run_optimize(cfg, spec, tmp_path / "out", device="cpu", log=lambda *a: None)


def test_nsga2_gives_a_pareto_set_of_two_objectives(tmp_path):
    text = SMALL + OPTIMIZE.replace('method = "cmaes"', 'method = "nsga2"').replace(
        'objectives = ["worst:dV_severity_top"]', 'objectives = ["mean:dV_severity_top", "mean:dV_impacts_top"]'
    )
    path = tmp_path / "opt.toml"
    path.write_text(text.replace("reevaluate = 2", "reevaluate = 4"))
    cfg, spec = load_optimize(path)
    r = run_optimize(cfg, spec, tmp_path / "out", device="cpu", log=lambda *a: None)
    cand = r.candidates
    a, b = "noisy_mean:dV_severity_top", "noisy_mean:dV_impacts_top"
    for i in range(len(cand)):  # no candidate dominates another (by the noisy values it was chosen on)
        others = cand.drop(index=i)
        assert not (
            (others[a] >= cand[a][i])
            & (others[b] >= cand[b][i])
            & ((others[a] > cand[a][i]) | (others[b] > cand[b][i]))
        ).any()
    assert (tmp_path / "out" / "plots" / "pareto.png").exists()


@pytest.mark.parametrize(
    "body, words",
    [
        ('method = "bfgs"', ["method = 'bfgs'", "cmaes"]),
        ('method = "cmaes"\nobjectives = ["worst:dV_energy", "mean:dV_energy"]', ["cmaes optimises one objective"]),
        ('objectives = ["worst:dV_energy"]\npopulation = 1', ["population = 1", ">= 2"]),
        (
            'objectives = ["worst:dV_energy"]\n[optimize.variables]\nclearance = { start = 1e-5, stop = 2e-5 }',
            ["clearance", "not an absorber parameter"],
        ),
        (
            'objectives = ["worst:dV_energy"]\n[optimize.variables]\nk_t = { start = 10.0, stop = 5.0 }',
            ["k_t stop = 5", "stop > start"],
        ),
        (
            'objectives = ["worst:dV_energy"]\n[optimize.variables]\nk_t = { start = 10.0, stop = 50.0 }\n[optimize.scenarios]\nm_pis = { start = 0.2, stop = 0.3 }',
            ["need n"],
        ),
        (
            'objectives = ["worst:dV_energy"]\n[optimize.variables]\nk_t = { start = 10.0, stop = 50.0 }\n[optimize.reference]\nname = "one"',
            ["[optimize.reference]: no absorber", "[optimize.reference.absorber]"],
        ),
        (
            'objectives = ["worst:dV_energy"]\n[optimize.variables]\nk_t = { start = 10.0, stop = 50.0 }\n[[optimize.reference.absorber]]\nk_t = -3.0',
            ["[optimize.reference] [absorber] k_t = -3.0", "expected a number >= 0"],
        ),
        (
            'objectives = ["worst:dV_energy"]\n[optimize.variables]\nk_t = { start = 10.0, stop = 50.0 }\n[optimize.reference]\ndesign = 1',
            ["[optimize.reference] design = 1", "unknown key"],
        ),
    ],
)
def test_bad_optimize_sections_are_one_line_exit_2(tmp_path, body, words):
    path = tmp_path / "bad.toml"
    path.write_text("[optimize]\n" + body + "\n")
    out = tmp_path / "out"
    p = subprocess.run(
        [sys.executable, "-m", "pistonnes", "optimize", str(path), "--out", str(out), "--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2, p.stderr
    assert len(lines) == 1 and lines[0].startswith("pistonnes: error: "), p.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not out.exists()


REFERENCED = (
    SMALL
    + """
[[absorber]]
mass_ratio = 0.0625
[[absorber]]
mass_ratio = 0.0625
k_l = 3.0

[optimize]
objectives = ["cvar0.5:dV_severity_top"]
generations = 1
population = 3
seed = 2
reevaluate = 2
[optimize.variables]
absorber.1.k_t = { start = 10.0, stop = 110.0 }
absorber.2.c_t = { start = 0.005, stop = 0.045 }
[optimize.scenarios]
speed_rpm = [3000.0, 4200.0]
n = 2
seed = 3
m_pis = { distribution = "uniform", start = 0.19, stop = 0.34 }
[optimize.reference]
name = "one pendulum of the same total mass"
[optimize.reference.absorber]
mass_ratio = 0.125
k_t = 70.0
c_t = 0.02
"""
)


def test_the_pick_is_set_against_a_reference_of_another_number_of_absorbers(tmp_path):
    """[optimize.reference] (here one pendulum against a search over two): the reference
    runs on the same scenarios and the same fresh cycles as the pick's reported number
    (replicate 2): its rows are an evaluator's of the reference config, value for value,
    the 2-DOF baselines are the pick's, and each reduction's paired difference is the
    pick's value minus the reference's, with an error of its own."""
    path = tmp_path / "ref.toml"
    path.write_text(REFERENCED)
    cfg, spec = load_optimize(path)
    assert spec.reference.config.n_absorbers == 1 and spec.reference.config.absorber.k_t == 70.0
    assert cfg.n_absorbers == 2 and spec.reference.config.solver == cfg.solver
    r = run_optimize(cfg, spec, tmp_path / "out", device="cpu", log=lambda *a: None, draw_plots=False)
    ref = r.reference
    assert ref["name"] == "one pendulum of the same total mass" and ref["replicate"] == 2
    assert ref["baselines_shared"] and ref["absorbers"]["mass_ratio"] == 0.125
    rows = pd.read_parquet(tmp_path / "out" / "reference.parquet")
    assert len(rows) == 4 and "gamma_peak" in rows and "gamma_peak_2" not in rows
    ev = ScenarioEvaluator(spec.scenario_config(spec.reference.config), [], device="cpu")
    try:
        again = ev.evaluate({}, replicate=2)
    finally:
        ev.close()
    np.testing.assert_array_equal(rows["severity_top"], again["severity_top"])
    second = pd.read_parquet(tmp_path / "out" / "evaluations" / "reevaluation-2.parquet")
    picked = second[np.isclose(second["k_t_1"], r.best["design"]["k_t_1"])]
    np.testing.assert_array_equal(picked["base_severity_top"], rows["base_severity_top"])
    cvar = ref["reductions"]["cvar0.5:dV_severity_top"]
    assert cvar["pick"] == pytest.approx(r.best["value"], abs=1e-9)
    assert cvar["difference"] == pytest.approx(cvar["pick"] - cvar["reference"], abs=1e-9)
    assert set(ref["reductions"]) == {
        "cvar0.5:dV_severity_top",
        "mean:dV_severity_top",
        "worst:dV_severity_top",
        "p_significant:dV_severity_top",
    }
    for x in ref["reductions"].values():
        assert np.isfinite(x["difference_se"]) and x["difference_se"] >= x["difference_se_noise"] > 0
    assert "pick - reference" in r.summary and json.loads((tmp_path / "out" / "optimize.json").read_text())["reference"]
