"""The seed's question, by a grid and by CMA-ES: which absorber has the best worst-case
severity improvement at the skirt top over 3000-4200 rpm (k_t 10-110 N m/rad³, c_t
0-0.045 N m s/rad)?

1. The grid: configs/paper.toml (770 designs: 7 speeds x 11 k_t x 10 c_t); its robust
   design (pistonnes best: max over designs of the min over speeds) is a maximum over
   noisy estimates, so it is re-evaluated on fresh cycles (replicate 2) at the 7 speeds.
2. CMA-ES (pistonnes optimize): the same objective, worst:dV_severity_top over the same
   7 speeds, a population a launch; its pick re-evaluated the same way (its replicate 2).

Prints a Markdown table (evaluations = design x speed integrations, baselines apart; wall
time; the re-evaluated worst case ± 1 se) and whether the optimiser's pick is at least as
good as the grid's within one standard error. Usage::

    python benchmarks/optimize_vs_grid.py --device cpu     # or --device cuda
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

import pistonnes
from pistonnes.analysis.best import best_from_folder
from pistonnes.config.plots import PlotsSpec
from pistonnes.config.sweep import SweepSpec
from pistonnes.optimize.evaluate import ScenarioEvaluator
from pistonnes.optimize.run import run_optimize, score
from pistonnes.optimize.spec import parse_optimize

ROOT = Path(__file__).resolve().parents[1]
SPEEDS = [3000.0 + 200.0 * k for k in range(7)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--population", type=int, default=8)
    ap.add_argument("--generations", type=int, default=8)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="pistonnes-vs-grid-"))
    try:
        run(work, args)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def run(work: Path, args) -> None:
    cfg = pistonnes.load_config(ROOT / "configs" / "paper.toml")
    t0 = time.perf_counter()
    sweep = pistonnes.run_sweep(cfg, work / "grid", device=args.device)
    grid_s = time.perf_counter() - t0
    b = best_from_folder(work / "grid", "severity_top")
    pick = b.robust.iloc[0]
    grid_noisy = float(b.robust["dV"].min())
    raw = {
        "method": "cmaes",
        "objectives": ["worst:dV_severity_top"],
        "generations": args.generations,
        "population": args.population,
        "seed": args.seed,
        "reevaluate": 4,
        "variables": {"k_t": {"start": 10.0, "stop": 110.0}, "c_t": {"start": 0.0, "stop": 0.045}},
        "scenarios": {"speed_rpm": SPEEDS},
    }
    base = cfg.with_sweep(SweepSpec(), PlotsSpec())  # the paper's physics, no grid
    spec = parse_optimize(raw, base)
    # the grid's pick on fresh cycles, as the optimiser's is (replicate 2)
    ev = ScenarioEvaluator(spec.scenario_config(base), ["absorber.k_t", "absorber.c_t"], device=args.device)
    try:
        rows = ev.evaluate(
            {"absorber.k_t": np.array([pick["k_t"]]), "absorber.c_t": np.array([pick["c_t"]])}, replicate=2
        )
        grid_re = score(rows, spec, ev, seed=2)
    finally:
        ev.close()
    name = "worst:dV_severity_top"
    t0 = time.perf_counter()
    r = run_optimize(base, spec, work / "opt", device=args.device, log=lambda *a: None, draw_plots=False)
    opt_s = time.perf_counter() - t0
    g_v, g_se = float(grid_re[name][0]), float(grid_re[name + "_se"][0])
    o_v, o_se = r.best["value"], r.best["se"]
    print(f"device: {r.device}; pistonnes {pistonnes.__version__}")
    print(
        "| method | evaluations (design x speed) | 2-DOF baselines | wall [s] | pick | as found | re-evaluated worst case |"
    )
    print("|---|---|---|---|---|---|---|")
    print(
        f"| grid, configs/paper.toml | {sweep.n_designs} | {sweep.n_ops} | {grid_s:.1f} | k_t {pick['k_t']:g}, c_t {pick['c_t']:g} "
        f"| {grid_noisy:+.1f} % | {g_v:+.1f} ± {g_se:.1f} % |"
    )
    d = r.best["design"]
    print(
        f"| CMA-ES, {args.generations} x {args.population}, 4 candidates re-evaluated twice | {r.evaluations} "
        f"({r.search_evaluations} searching) | {r.baseline_runs} | {opt_s:.1f} | k_t {d['k_t']:.1f}, c_t {d['c_t']:.4f} "
        f"| {r.best['noisy']:+.1f} % | {o_v:+.1f} ± {o_se:.1f} % |"
    )
    diff = o_v - g_v
    print(
        f"\noptimiser - grid = {diff:+.1f} ± {np.hypot(o_se, g_se):.1f} %: "
        + (
            "at least as good within one standard error"
            if diff >= -np.hypot(o_se, g_se)
            else "WORSE than the grid's by more than one se"
        )
        + f"; evaluations {r.evaluations} against {sweep.n_designs}"
    )


if __name__ == "__main__":
    main()
