"""Time kernel variants on one GPU (or check them on the CPU): register caps per thread, threads per block,
predictor orders and precisions, on the same designs and steps; an older kernel too, when
a copy of that package is given (it runs in a subprocess: two packages named pistonnes
cannot share one process).

    python benchmarks/gpu_variants.py --variants "predictor=1;predictor=2,block_dim=128" --precisions float64,float32 [--baseline DIR]
    python benchmarks/gpu_variants.py --pendulums 1,2,3 --precisions float64 [--baseline DIR]

``--pendulums`` times the models of n pendulums on the pin (benchmarks/integrator.py's
random_designs: each pendulum 1/n of the mass ratio, stiffness and damping of the
one-pendulum designs), each variant for each n; the rows name the model. The older
kernel of --baseline is the one-pendulum model's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from pistonnes.model.layout import ONE_PENDULUM

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import dataclasses, json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from pistonnes.config import Config
from pistonnes.solver.runner import Batch, integrate
from pistonnes.model.layout import ONE_PENDULUM, S_STEPS
from benchmarks.integrator import horizon_drive, random_designs
n, steps, precision, tol, device = int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], float(sys.argv[5]), sys.argv[6]
cfg = Config()
d = horizon_drive(steps)
params = random_designs(n)  # the same designs as the other rows
s = dataclasses.replace(cfg.solver, precision=precision, warmup_cycles=0, eval_cycles=1, tol=tol)
batch = Batch(params, np.zeros(n, dtype=np.int64), (d,))
first = integrate(batch, s, ONE_PENDULUM, device)
times = [integrate(batch, s, ONE_PENDULUM, device).run_s for _ in range(3)]
st = first.stats
print(json.dumps(dict(steps_per_s=float(st[:, S_STEPS].sum()) / float(np.median(times)), compile_s=first.compile_s)))
"""


def main(argv=None):
    sys.path.insert(0, str(ROOT))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="262144", help="batch sizes, comma-separated")
    ap.add_argument("--tol", type=float, default=None, help="corrector tolerance (default: the solver's, 1e-3)")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--variants", default="", help="';'-separated kernel tunings (Tuning.from_spec); '' is the default")
    ap.add_argument("--precisions", default="float64,float32")
    ap.add_argument("--baseline-label", default="older kernel", help="what the --baseline package is")
    ap.add_argument("--baseline", help="folder holding an older pistonnes package")
    ap.add_argument("--identical", action="store_true", help="also time N copies of one design (no warp divergence)")
    ap.add_argument("--best", help="write the fastest float64 one-pendulum variant's spec to this file")
    ap.add_argument("--pendulums", default="1", help="models timed: pendulums on the pin, comma-separated (default 1)")
    ap.add_argument(
        "--device", default="cuda:0", help="cuda:0, or cpu to check the variants on a machine without a GPU"
    )
    args = ap.parse_args(argv)
    import dataclasses

    from benchmarks.integrator import horizon_drive, random_designs, variant
    from pistonnes.config import Config
    from pistonnes.model.layout import S_EVALS, S_STEPS, pendulums
    from pistonnes.solver.runner import Batch, Workspace, integrate

    drive = horizon_drive(args.steps)
    sizes = [int(x) for x in args.n.split(",")]
    tol = Config().solver.tol if args.tol is None else args.tol
    device = args.device
    rows = []
    counts = [int(x) for x in args.pendulums.split(",")]
    for count, precision, n in ((c, p, n) for c in counts for p in args.precisions.split(",") for n in sizes):
        model = pendulums(count)
        label = precision if count == 1 else f"{precision}, {model.name} ({count} pendulums)"
        params = random_designs(n, pendulums_on_pin=count)
        s = dataclasses.replace(Config().solver, precision=precision, warmup_cycles=0, eval_cycles=1, tol=tol)
        batch = Batch(params, np.zeros(n, dtype=np.int64), (drive,))
        ws = Workspace(n, device, precision, model=model)
        reference = None  # the first variant's stats: the others that compute the same must match
        for spec in args.variants.split(";"):
            tuning, predictor = variant(spec)
            sv = dataclasses.replace(s, predictor=predictor or s.predictor)
            first = integrate(batch, sv, model, device, workspace=ws, tuning=tuning)
            times = [integrate(batch, sv, model, device, workspace=ws, tuning=tuning).run_s for _ in range(3)]
            steps = float(first.stats[:, S_STEPS].sum())
            if "predictor" not in spec:  # the predictor changes the corrector's start
                if reference is None:
                    reference = first.stats
                elif not np.array_equal(first.stats, reference, equal_nan=True):
                    worst = np.nanmax(np.abs(first.stats - reference) / np.maximum(np.abs(reference), 1e-300))
                    print(f"  {label} {spec}: stats differ from the first variant's (largest relative {worst:.2g})")
            rows.append(
                (
                    label,
                    n,
                    spec or "default",
                    steps / np.median(times),
                    float(first.stats[:, S_EVALS].sum()) / steps,
                    first.compile_s,
                )
            )
            print(f"  {label} N={n} {spec or 'default'}: {rows[-1][3]:.3g} system-steps/s", flush=True)
    n = sizes[0]
    params = random_designs(n)
    if args.identical:
        s = dataclasses.replace(Config().solver, warmup_cycles=0, eval_cycles=1, tol=tol)
        same = Batch(np.repeat(params[:1], n, axis=0), np.zeros(n, dtype=np.int64), (drive,))
        first = integrate(same, s, ONE_PENDULUM, device)
        times = [integrate(same, s, ONE_PENDULUM, device).run_s for _ in range(3)]
        steps = float(first.stats[:, S_STEPS].sum())
        rows.append(
            (
                "float64, one design repeated",
                n,
                "-",
                steps / np.median(times),
                float(first.stats[:, S_EVALS].sum()) / steps,
                first.compile_s,
            )
        )
    if args.baseline:
        for precision in ("float64",):
            out = subprocess.run(
                [sys.executable, "-c", CHILD, args.baseline, str(n), str(args.steps), precision, str(tol), device],
                capture_output=True,
                text=True,
                env=dict(os.environ),
            )
            if out.returncode == 0:
                r = json.loads(out.stdout.strip().splitlines()[-1])
                rows.append(
                    (f"{precision} ({args.baseline_label})", n, "-", r["steps_per_s"], float("nan"), r["compile_s"])
                )
            else:
                print(out.stderr[-2000:])
    if args.best:
        timed = [
            (sps, spec) for p, size, spec, sps, it, c in rows if p == "float64" and size == sizes[0] and spec != "-"
        ]
        Path(args.best).write_text(max(timed)[1].replace("default", "") + "\n")
    print(
        f"\ntol {tol:g}, {args.steps:,} steps\n| precision | N | kernel tuning | system-steps/s | iterations/step | compile/load s |\n|---|---|---|---|---|---|"
    )
    for p, size, cap, sps, it, c in rows:
        print(f"| {p} | {size:,} | {cap} | {sps:.3g} | {it:.2f} | {c:.1f} |")


if __name__ == "__main__":
    main()
