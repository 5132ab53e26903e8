"""Convergence study (MODEL.md §7 item 7): cycle-mean impact criteria of the default
design and its 2-DOF baseline at dt in {5, 2.5} us, corrector tolerance over four
decades and 10, 20 and 40 evaluation cycles, with standard errors. Prints a Markdown
table; each row's z column compares its severity means with the most refined run
(dt 2.5 us, the tightest tol, the most cycles) in units of the combined standard error.

    python benchmarks/convergence.py [--device cpu] [--long 200] [--out docs/convergence_table.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from pistonnes.analysis.estimates import metric_columns
from pistonnes.config import Config
from pistonnes.drive.tables import OperatingPoint, build_drive
from pistonnes.model.layout import BASELINE, ONE_PENDULUM
from pistonnes.solver.devices import resolve_device
from pistonnes.solver.runner import Batch, design_row, integrate

COLUMNS = ("severity_top", "severity_bottom", "impacts_top", "impacts_bottom", "energy")


def study(device: str, dts, tols, cycles, warmup: int):
    cfg = Config()
    op = OperatingPoint.from_config(cfg)
    row = design_row(cfg)[None, :]
    rows = []
    for dt in dts:
        for n_eval in cycles:
            drive = build_drive(op, dt, warmup + n_eval)
            batch = Batch(row, np.zeros(1, dtype=np.int64), (drive,))
            for tol in tols:
                solver = dataclasses.replace(cfg.solver, dt=dt, tol=tol, warmup_cycles=warmup, eval_cycles=n_eval)
                for model in (BASELINE, ONE_PENDULUM):
                    t0 = time.perf_counter()
                    res = integrate(batch, solver, model, device)
                    m = metric_columns(res.stats, res.flags, model).iloc[0]
                    rows.append(
                        {
                            **{k: m[k] for k in m.index},
                            "model": model.name,
                            "dt_us": dt * 1e6,
                            "tol": tol,
                            "cycles": n_eval,
                            "wall_s": time.perf_counter() - t0,
                        }
                    )
    return rows


def se(r, name):
    return r[name + "_std"] / np.sqrt(r["cycles"])


def render(rows) -> str:
    out = []
    for model in ("2dof", "3dof"):
        mine = [r for r in rows if r["model"] == model]
        ref = max(mine, key=lambda r: (r["cycles"], -r["dt_us"], -r["tol"]))
        out.append(
            f"\n**{model}** (reference for z: dt {ref['dt_us']:g} us, tol {ref['tol']:g}, {ref['cycles']} cycles)\n"
        )
        out.append(
            "| dt [us] | tol | cycles | iter/step | severity_top [m/s^2] | severity_bottom [m/s^2] | impacts_top | impacts_bottom | energy [mJ] | z sev. top | z sev. bottom |"
        )
        out.append("|---|---|---|---|---|---|---|---|---|---|---|")
        for r in sorted(mine, key=lambda r: (r["cycles"], -r["dt_us"], -r["tol"])):
            cells = [f"{r['dt_us']:g}", f"{r['tol']:g}", f"{r['cycles']}", f"{r['iterations_per_step']:.2f}"]
            for name in COLUMNS:
                scale = 1e3 if name == "energy" else 1.0
                cells.append(f"{r[name] * scale:.4g} ± {se(r, name) * scale:.2g}")
            for name in ("severity_top", "severity_bottom"):
                if r is ref:
                    cells.append("-")
                else:
                    z = (r[name] - ref[name]) / np.hypot(se(r, name), se(ref, name))
                    cells.append(f"{z:+.1f}")
            out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--tols", default="1e-2,1e-3,1e-4,1e-5")
    ap.add_argument("--cycles", default="10,20,40")
    ap.add_argument("--long", type=int, default=0, help="also run this many cycles (tighter errors)")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--out", help="also write the table to this Markdown file")
    args = ap.parse_args(argv)
    device = resolve_device(args.device)
    cycles = [int(c) for c in args.cycles.split(",")] + ([args.long] if args.long else [])
    rows = study(device, (5e-6, 2.5e-6), [float(t) for t in args.tols.split(",")], cycles, args.warmup)
    text = render(rows)
    print(
        f"convergence study on {device}: default design, 3500 rpm, {args.warmup} warm-up cycles; mean ± standard error"
    )
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    sys.exit(main())
