"""A finished sweep's picks integrated again on a fresh set of starts
(pistonnes.sweep.reevaluate): the same integration as the sweep's (set 0 gives its rows
back, bit for bit), an independent evaluation's on the fresh set, a fresh realisation
unlike the search's, and both values in ``pistonnes best`` and the sweep's summary."""

import dataclasses
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import pistonnes
from pistonnes.analysis.best import _pm, best_designs, best_from_folder, best_text
from pistonnes.config.sweep import SweepSpec
from pistonnes.errors import QueryError
from pistonnes.optimize.evaluate import ScenarioEvaluator
from pistonnes.sweep.reevaluate import FRESH, integrate_again, reevaluate_best

CONFIG = """\
[solver]
warmup_cycles = 1
max_warmup_cycles = 1
eval_cycles = 2
replicates = {k}
start_seed = 7

[sweep]
speed_rpm = [3000.0, 4000.0]
k_t = [20.0, 110.0]
c_t = [0.0, 0.01]

[plots]
maps = []
"""
METRICS = ("severity_top", "base_severity_top", "dV_severity_top", "dV_severity_top_se", "energy", "dV_energy")


@pytest.fixture(scope="module", params=[1, 3], ids=["k1", "k3"])
def sweep(request, tmp_path_factory):
    """A tiny sweep (8 designs at 2 speeds) run by the command, with one start per
    design (k = 1) or three (k = 3); its folder, config text and printed summary."""
    text = CONFIG.format(k=request.param)
    folder = tmp_path_factory.mktemp(f"reevaluate{request.param}")
    (folder / "sweep.toml").write_text(text)
    out = folder / "sweep"
    proc = subprocess.run(
        [sys.executable, "-m", "pistonnes", "sweep", str(folder / "sweep.toml"), "--out", str(out), "--device", "cpu"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return out, text, proc.stdout


def _picks(b):
    """Every row the answer shows with a re-evaluated value, with the table it is in."""
    tables = {"best": b.best, "robust": b.robust, "default": b.default}
    return pd.concat([t.assign(table=name) for name, t in tables.items() if len(t)], ignore_index=True)


def test_set_zero_is_the_sweeps_own_integration_bit_for_bit(sweep):
    """Integrating the picks' design ids again on the sweep's own starts (set 0) gives
    their dataset rows back, every metric column: the re-evaluation runs the sweep's
    code on the sweep's designs, and only the starts differ on a fresh set."""
    out, text, _ = sweep
    df = pistonnes.read_sweep(out).set_index("design_id")
    ids = best_from_folder(out).pick_ids()
    again, took = integrate_again(pistonnes.load_config(text), ids, fresh=0, device="cpu")
    assert list(again["design_id"]) == list(ids) and took["baselines"] == 2
    for c in (*METRICS, "status", "op_id", "k_t", "c_t", "speed_rpm", "replicates"):
        np.testing.assert_array_equal(again[c].to_numpy(), df.loc[ids, c].to_numpy(), err_msg=c)


def test_the_reevaluated_rows_are_an_independent_evaluation_on_the_fresh_set(sweep):
    """Each pick's re-evaluated ΔV and se equal, bit for bit, the optimiser's evaluator
    (another path: the design as variables over the speeds alone) at replicate 1 for
    the same design at the same speed: same code, same fresh start and baseline."""
    out, text, _ = sweep
    b = reevaluate_best(out, best_from_folder(out), device="cpu")
    assert b.reevaluation is not None and b.reevaluation.fresh == FRESH == 1
    cfg = pistonnes.load_config(text)
    speeds = SweepSpec(tuple(a for a in cfg.sweep.axes if a.column == "speed_rpm"))
    ev = ScenarioEvaluator(cfg.with_sweep(speeds), ["absorber.k_t", "absorber.c_t"], device="cpu")
    picks = _picks(b)
    try:
        rows = ev.evaluate({"absorber.k_t": picks["k_t"].to_numpy(), "absorber.c_t": picks["c_t"].to_numpy()}, 1)
    finally:
        ev.close()
    for i, pick in picks.iterrows():
        mine = rows[(rows["design"] == i) & (rows["speed_rpm"] == pick["speed_rpm"])]
        assert len(mine) == 1 and pick["status_fresh"] == "ok"
        assert pick["dV_fresh"] == mine["dV_severity_top"].iloc[0], pick["table"]
        assert pick["se_fresh"] == mine["dV_severity_top_se"].iloc[0], pick["table"]
        assert pick["significant_fresh"] == bool(mine["dV_severity_top_significant"].iloc[0])


def test_the_reevaluated_value_is_a_fresh_realisation_not_the_search_one(sweep):
    """On the fresh set every pick's ΔV differs from the search's (another trajectory),
    and a second re-evaluation gives the same numbers (the fresh set is seeded)."""
    out, _, _ = sweep
    b = best_from_folder(out)
    once, twice = (reevaluate_best(out, b, device="cpu") for _ in range(2))
    picks = _picks(once)
    assert len(picks) >= 3 and np.isfinite(picks["dV_fresh"]).all()
    assert (picks["dV_fresh"] != picks["dV"]).all()
    np.testing.assert_array_equal(_picks(twice)["dV_fresh"], picks["dV_fresh"])


def test_the_command_prints_the_search_value_beside_the_reevaluated_one(sweep):
    """``pistonnes best`` shows, row by row, the search's ΔV ± se | the re-evaluated one
    (as reevaluate_best computes them here), and says on what starts; --no-reevaluate
    prints today's answer, the search's values alone."""
    out, _, _ = sweep
    b = reevaluate_best(out, best_from_folder(out, n=2), device="cpu")
    run = [sys.executable, "-m", "pistonnes", "best", str(out), "--n", "2"]
    proc = subprocess.run(run, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "search | re-evaluated on fresh starts (set 1)" in proc.stdout
    assert "fresh starts (set 1: " in proc.stdout and "--no-reevaluate skips it" in proc.stdout
    for _, r in b.best.iterrows():
        assert f": {_pm(r['dV'], r['se'])} | {_pm(r['dV_fresh'], r['se_fresh'])}" in proc.stdout
    robust = b.robust.loc[b.robust["dV_fresh"].idxmin()]
    assert f"| re-evaluated worst {_pm(robust['dV_fresh'], robust['se_fresh'])}" in proc.stdout
    quick = subprocess.run([*run, "--no-reevaluate"], capture_output=True, text=True, timeout=300)
    assert quick.returncode == 0, quick.stderr
    assert quick.stdout.strip() == best_text(best_from_folder(out, n=2), folder=out)
    assert "re-evaluated" not in quick.stdout and " | " not in quick.stdout


def test_the_sweeps_summary_leads_its_best_line_with_the_reevaluated_value(sweep):
    """The summary printed after the sweep: its 'best at every operating point' line
    gives the robust design's re-evaluated worst ΔV first, the search's after it."""
    out, _, stdout = sweep
    b = reevaluate_best(out, best_from_folder(out), device="cpu", short=True)
    line = next(x for x in stdout.splitlines() if "best at every one of the 2 operating points" in x)
    fresh = b.robust.loc[b.robust["dV_fresh"].idxmin()]
    search = b.robust.loc[b.robust["dV"].idxmin()]
    want = f": re-evaluated worst {_pm(fresh['dV_fresh'], fresh['se_fresh'])}"
    assert want in line and f"| search worst {_pm(search['dV'], search['se'])}" in line
    assert line.index(want) < line.index("| search")
    assert "re-evaluated on fresh starts (set 1)" in stdout
    assert b.reevaluation.rows == len(b.robust) + len(b.default) - len(
        set(b.robust.design_id) & set(b.default.design_id)
    )


def test_without_a_pick_nothing_is_integrated_and_without_ids_it_says_so(tmp_path):
    """No design ok: the answer comes back as it is, without reading the folder (none
    here). A table without design_id (not a sweep's) cannot be integrated again."""
    rows = pd.DataFrame(
        {
            "speed_rpm": [3000.0, 3000.0],
            "k_t": [20.0, 110.0],
            "dV_severity_top": [np.nan, np.nan],
            "dV_severity_top_se": [np.nan, np.nan],
            "dV_severity_top_significant": pd.array([pd.NA, pd.NA], dtype="boolean"),
            "status": ["diverged", "diverged"],
        }
    )
    axes = [
        {"name": "speed.speed_rpm", "column": "speed_rpm", "kind": "drive", "sampled": False},
        {"name": "absorber.k_t", "column": "k_t", "kind": "absorber", "sampled": False},
    ]
    failed = best_designs(rows.assign(design_id=[0, 1]), axes, {"absorber": {"k_t": 65.0}}, {})
    assert reevaluate_best(tmp_path / "absent", failed) is failed
    ok = rows.assign(dV_severity_top=[5.0, 1.0], dV_severity_top_se=1.0, status="ok")
    ok["dV_severity_top_significant"] = pd.array([True, False], dtype="boolean")
    with pytest.raises(QueryError, match="no design_id"):
        reevaluate_best(tmp_path / "absent", best_designs(ok, axes, {"absorber": {"k_t": 65.0}}, {}))


def test_a_config_that_does_not_rebuild_the_sweeps_designs_is_refused(sweep):
    """The rows integrated again must be the picks': a pick whose dataset values are not
    what the config gives its design_id is an error, not a re-evaluation of another design."""
    out, _, _ = sweep
    b = best_from_folder(out)
    wrong = b.robust.assign(k_t=b.robust["k_t"] + 1.0)
    with pytest.raises(QueryError, match=r"design_id \d+: the dataset's config gives k_t = "):
        reevaluate_best(out, dataclasses.replace(b, robust=wrong), device="cpu", short=True)


def test_a_reevaluation_that_cannot_run_here_leaves_the_search_answer_and_says_why(sweep):
    """``--device cuda`` on a machine without a GPU: the search's answer, exit 0, and
    one line saying why it was not re-evaluated (the device's own error)."""
    from pistonnes.solver.devices import cuda_count

    if cuda_count() > 0:
        pytest.skip("this machine has a CUDA device: the re-evaluation runs there")
    out, _, _ = sweep
    proc = subprocess.run(
        [sys.executable, "-m", "pistonnes", "best", str(out), "--device", "cuda"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().splitlines()[-1].startswith("  Not re-evaluated: device = 'cuda': ")
    assert " | " not in proc.stdout
