"""Bit for bit: the 2-DOF baseline and the one-pendulum model of this checkout against
another revision of pistonnes (a folder holding its package), on the CPU.

Not a test (it needs a second checkout, and it holds only while no change of the
numbers is meant): a tool for refactors of the kernels that must not change what they
compute. Each side runs in its own process (two packages named pistonnes cannot share
one), with the same random designs, drives and states, and writes its results; then
every array is compared with np.testing.assert_array_equal (NaN equal to NaN).

    python tests/compare_revision.py OTHER_CHECKOUT [--designs 32] [--out DIR]
    python tests/compare_revision.py OTHER_CHECKOUT --time 8

What is compared, float64 and float32, 2-DOF and one pendulum: the stats, the per-cycle
series and the flags of random designs at two operating points sharing one batch, over
several engine cycles with the stationarity check active; every 40th step's history of
eight of them over two cycles; and the accelerations and loads at random states.
Only calls that both revisions offer are used (integrate(batch, solver, with_absorber,
...) and evaluate_accelerations(..., with_absorber)); where a side takes a layout.Model
instead of the flag (this checkout takes nothing else), a shim in its process passes
BASELINE or ONE_PENDULUM for it.

``--time ROUNDS`` times instead the one-pendulum model on the CPU, both sides alternated
ROUNDS times (benchmarks/integrator.py's 1,024 random designs and 20,000 steps, 5
repeats each): system-steps per second of process CPU time, the best of all rounds, which
other jobs on a shared machine disturb far less than wall time.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import dataclasses, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from pistonnes.config import Config
from pistonnes.drive.tables import OperatingPoint, build_drive
import pathlib as _pathlib
import pistonnes as _pistonnes

if (_pathlib.Path(_pistonnes.__file__).parent / 'model').is_dir():  # the package's layout since issue 29
    from pistonnes.model.layout import BASELINE, ONE_PENDULUM, P
    from pistonnes.solver.runner import Batch, design_row, evaluate_accelerations, integrate
else:  # a revision before it, which reads the with_absorber flag itself
    from pistonnes.layout import P
    from pistonnes.sweep.runner import Batch, design_row, evaluate_accelerations, integrate
    BASELINE, ONE_PENDULUM = False, True
integrate_model, accelerations_of_model = integrate, evaluate_accelerations
def integrate(batch, solver, absorber, *args, **kw):  # the calls below pass the flag; a Model where one is taken
    return integrate_model(batch, solver, ONE_PENDULUM if absorber else BASELINE, *args, **kw)
def evaluate_accelerations(params, state, drive, absorber, **kw):
    return accelerations_of_model(params, state, drive, ONE_PENDULUM if absorber else BASELINE, **kw)

n, out = int(sys.argv[2]), sys.argv[3]
rng = np.random.default_rng(20261216)
base = design_row(Config())
params = np.repeat(base[None, :], n, axis=0)
ranges = dict(k_t=(10, 110), c_t=(0.0, 0.045), mass_ratio=(0.05, 0.2), L_t=(0.04, 0.06), k_l=(0.0, 5.0),
              I_pis=(1.5e-4, 3e-4), clearance=(12e-6, 24e-6), zeta_H=(0.005, 0.02))
for name, (lo, hi) in ranges.items():
    params[:, P[name]] = rng.uniform(lo, hi, n)
ops = (rng.uniform(size=n) < 0.5).astype(np.int64)
results = {}
for precision in ("float64", "float32"):
    cfgs = [Config().replace(**{"speed.speed_rpm": rpm, "solver.precision": precision}) for rpm in (3300.0, 4100.0)]
    s = dataclasses.replace(cfgs[0].solver, warmup_cycles=1, eval_cycles=3, max_warmup_cycles=8)
    drives = tuple(build_drive(OperatingPoint.from_config(c), s.dt, s.max_cycles) for c in cfgs)
    short = dataclasses.replace(s, warmup_cycles=1, eval_cycles=1, max_warmup_cycles=1)
    for absorber in (False, True):
        key = f"{precision}_{'3dof' if absorber else '2dof'}"
        r = integrate(Batch(params, ops, drives), s, absorber, "cpu", keep_series=True)
        results[key + "_stats"], results[key + "_series"], results[key + "_flags"] = r.stats, r.series, r.flags
        h = integrate(Batch(params[:8], ops[:8], drives), short, absorber, "cpu", record_stride=40)
        results[key + "_history"], results[key + "_history_stats"] = h.history, h.stats
        states = np.column_stack([rng.uniform(-2, 2, n) * params[:, P["clearance"]],
                                  rng.uniform(-2, 2, n) * params[:, P["clearance"]],
                                  rng.uniform(-1, 1, n), rng.normal(0, 0.3, n), rng.normal(0, 0.3, n),
                                  rng.normal(0, 20, n)])
        drive = np.column_stack([rng.uniform(-6000, 6000, n), rng.uniform(-0.32, 0.32, n), rng.uniform(-200, 4e4, n)])
        results[key + "_accelerations"] = evaluate_accelerations(params, states, drive, absorber, precision=precision)
np.savez(out, **results)
print("wrote", len(results), "arrays")
"""


TIMING = r"""
import dataclasses, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from benchmarks.integrator import horizon_drive, random_designs
from pistonnes.config import Config
import pathlib as _pathlib
import pistonnes as _pistonnes

if (_pathlib.Path(_pistonnes.__file__).parent / 'model').is_dir():  # the package's layout since issue 29
    from pistonnes.model.layout import ONE_PENDULUM, S_STEPS
    from pistonnes.solver.runner import Batch, Workspace, integrate
else:  # a revision before it, which reads the with_absorber flag itself
    from pistonnes.layout import S_STEPS
    from pistonnes.sweep.runner import Batch, Workspace, integrate
    ONE_PENDULUM = True
integrate_model = integrate
integrate = lambda batch, s, absorber, *a, **kw: integrate_model(batch, s, ONE_PENDULUM, *a, **kw)  # the calls' True
n, steps, repeats = 1024, 20000, 5
s = dataclasses.replace(Config().solver, warmup_cycles=0, eval_cycles=1)
batch = Batch(random_designs(n), np.zeros(n, dtype=np.int64), (horizon_drive(steps),))
ws = Workspace(n, "cpu")
total = float(integrate(batch, s, True, "cpu", workspace=ws).stats[:, S_STEPS].sum())
best = 0.0
for _ in range(repeats):
    t0 = time.process_time()
    integrate(batch, s, True, "cpu", workspace=ws)
    best = max(best, total / (time.process_time() - t0))
print(best)
"""


def time_sides(sides: list[Path], rounds: int) -> None:
    best = {side: 0.0 for side in sides}
    for k in range(rounds):
        for side in sides:
            done = subprocess.run([sys.executable, "-c", TIMING, str(side)], capture_output=True, text=True)
            if done.returncode:
                raise SystemExit(f"{side}: {done.stderr[-3000:]}")
            rate = float(done.stdout.strip().splitlines()[-1])
            best[side] = max(best[side], rate)
            print(f"  round {k + 1}, {side}: {rate:.4g} system-steps per CPU second", flush=True)
    for side in sides:
        print(f"{side}: best {best[side]:.4g} system-steps per CPU second")


def run_side(package: Path, n: int, out: Path) -> None:
    done = subprocess.run([sys.executable, "-c", CHILD, str(package), str(n), str(out)], capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"{package}: {done.stderr[-3000:]}")
    print(f"{package}: {done.stdout.strip().splitlines()[-1]}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("other", help="a checkout of another revision (the folder holding its pistonnes package)")
    ap.add_argument("--designs", type=int, default=32)
    ap.add_argument("--out", help="keep the two result files here")
    ap.add_argument("--time", type=int, metavar="ROUNDS", help="time the CPU kernel instead, both sides alternated")
    args = ap.parse_args(argv)
    if args.time:
        time_sides([Path(args.other).resolve(), ROOT], args.time)
        return
    work = Path(args.out or tempfile.mkdtemp(prefix="pistonnes-compare-"))
    work.mkdir(parents=True, exist_ok=True)
    mine, theirs = work / "this.npz", work / "other.npz"
    run_side(ROOT, args.designs, mine)
    run_side(Path(args.other).resolve(), args.designs, theirs)
    a, b = np.load(mine), np.load(theirs)
    assert sorted(a.files) == sorted(b.files), (sorted(a.files), sorted(b.files))
    failed = []
    for name in sorted(a.files):
        try:
            np.testing.assert_array_equal(a[name], b[name])
            print(f"  {name}: identical {a[name].shape}")
        except AssertionError as e:
            failed.append(name)
            print(f"  {name}: DIFFERS\n{str(e)[:600]}")
    print("all identical" if not failed else f"{len(failed)} of {len(a.files)} arrays differ: {', '.join(failed)}")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
