"""Are a design's reported value and standard error honest over its starts? The
calibration study behind [solver] replicates (docs/convergence.md, "Replicates").

A lightly damped pendulum may lock into a periodic orbit (NES capture) or not, and which
one, and when, depends on its start; one trajectory's time average, and its error bar,
then says little about the design. For each design of a grid spanning c_t 0-0.045
(0 and 0.0015 included), k_t 10-110, two engine speeds, two pendulum lengths and two mass
ratios:

- A, the default: ``replicates`` starts of fresh set 0 (pistonnes.solver.starts), each
  with the default solver (warm-up until stationary, eval_cycles evaluation cycles); its
  mean and standard error as the sweep reports them (statistics.replicate_summary);
- B, an independent long estimate: LONG_STARTS other starts (fresh set 1), each after
  LONG_WARMUP warm-up cycles, over LONG_CYCLES evaluation cycles, estimated the same way.

``within_a``/``within_b`` keep each estimate's within-window standard error (the one a
single trajectory would report), for comparing estimators.

If A's standard error is honest, z = (A - B) / sqrt(se_A^2 + se_B^2) has rms about 1
for every c_t (severity top and bottom, energy) and |z| > 3 is rare. Designs that A
flags (not ok: unsettled, outside the bore) are counted and left out of z.

    python benchmarks/replicates_calibration.py [--reduced] [--replicates K] [--eval-cycles N] [--seed S] [--out FILE]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import itertools
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pistonnes.analysis.estimates import metric_columns, replicate_summary  # noqa: E402
from pistonnes.config import Config  # noqa: E402
from pistonnes.drive.tables import OperatingPoint, build_drive  # noqa: E402
from pistonnes.model.layout import ONE_PENDULUM, P  # noqa: E402
from pistonnes.solver.host import available_cores  # noqa: E402
from pistonnes.solver.runner import Batch, design_row, integrate  # noqa: E402
from pistonnes.solver.starts import replicate_initial  # noqa: E402

METRICS = ("severity_top", "severity_bottom", "energy")
C_T = (0.0, 0.0015, 0.0025, 0.005, 0.01, 0.02, 0.045)
SPEEDS = (3000.0, 4200.0)
L_T = (0.04, 0.06)
MASS_RATIO = (0.1, 0.15)
LONG_STARTS, LONG_WARMUP, LONG_CYCLES = 8, 200, 40


def design_set(reduced: bool) -> list[dict]:
    """The designs: every c_t x k_t x speed x L_t x mass ratio (168 reduced, 336 full)."""
    k_t = (10.0, 60.0, 110.0) if reduced else (10.0, 30.0, 50.0, 70.0, 90.0, 110.0)
    return [
        dict(c_t=c, k_t=k, speed_rpm=v, L_t=lt, mass_ratio=mu)
        for c, k, v, lt, mu in itertools.product(C_T, k_t, SPEEDS, L_T, MASS_RATIO)
    ]


def _integrate(cfg: Config, rows: list[dict], solver, k: int, fresh: int) -> pd.DataFrame:
    """Every design of ``rows`` (one speed) from k starts of fresh set ``fresh``, on the CPU
    over the cores: replicate_summary's rows, one per design."""
    drive = build_drive(OperatingPoint.from_config(cfg), solver.dt, solver.max_cycles)
    params = np.repeat(design_row(cfg)[None, :], len(rows), axis=0)
    for row, d in zip(params, rows, strict=True):
        for name in ("k_t", "c_t", "L_t", "mass_ratio"):
            row[P[name]] = d[name]
    initial = replicate_initial(params[:, P["clearance"]], None, k, solver.start_seed, fresh, solver.start_angle, False)
    params = np.repeat(params, k, axis=0)
    parts = np.array_split(np.arange(len(params)), min(available_cores(), len(params)))
    with cf.ThreadPoolExecutor(len(parts)) as pool:
        futures = [
            pool.submit(
                integrate,
                Batch(params[p], np.zeros(len(p), np.int64), (drive,), initial[p]),
                solver,
                ONE_PENDULUM,
                "cpu",
            )
            for p in parts
        ]
        results = [f.result() for f in futures]
    stats = np.concatenate([r.stats for r in results])
    flags = np.concatenate([r.flags for r in results])
    rows = metric_columns(stats, flags, ONE_PENDULUM)
    out = replicate_summary(rows, k, ONE_PENDULUM)[0]
    for m in METRICS:  # the within-window part of the standard error, for the study of estimators
        out[m + "_within"] = np.sqrt(np.mean(rows[m + "_se"].to_numpy().reshape(-1, k) ** 2, axis=1) / k)
    return out


def calibration(reduced: bool, replicates: int | None = None, long_warmup: int = LONG_WARMUP, **solver) -> pd.DataFrame:
    """One row per design and metric: A's and B's means and standard errors, z, A's
    status; ``solver``: [solver] keys of A that differ from the defaults."""
    base = Config()
    default = dataclasses.replace(base.solver, **solver)
    replicates = replicates or default.replicates
    long = dataclasses.replace(
        base.solver,
        warmup_cycles=long_warmup,
        max_warmup_cycles=long_warmup,
        eval_cycles=LONG_CYCLES,
        start_seed=default.start_seed,  # B's starts: fresh set 1 of A's seed
    )
    designs = design_set(reduced)
    out = []
    for speed in SPEEDS:
        rows = [d for d in designs if d["speed_rpm"] == speed]
        cfg = base.replace(**{"speed.speed_rpm": speed})
        a = _integrate(cfg, rows, default, replicates, fresh=0)
        b = _integrate(cfg, rows, long, LONG_STARTS, fresh=1)
        for i, d in enumerate(rows):
            for m in METRICS:
                se = np.hypot(a[m + "_se"].iloc[i], b[m + "_se"].iloc[i])
                out.append(
                    dict(
                        **d,
                        metric=m,
                        a=a[m].iloc[i],
                        se_a=a[m + "_se"].iloc[i],
                        b=b[m].iloc[i],
                        se_b=b[m + "_se"].iloc[i],
                        sd_starts_a=a[m + "_sd_starts"].iloc[i],
                        sd_starts_b=b[m + "_sd_starts"].iloc[i],
                        within_a=a[m + "_within"].iloc[i],
                        within_b=b[m + "_within"].iloc[i],
                        z=(a[m].iloc[i] - b[m].iloc[i]) / se,
                        status=str(a["status"].iloc[i]),
                        capture_a=a["capture_probability"].iloc[i],
                        capture_b=b["capture_probability"].iloc[i],
                        warmup_a=a["warmup_used"].iloc[i],
                        k_a=replicates,
                    )
                )
    return pd.DataFrame(out)


def rms(z) -> float:
    z = np.asarray(z, dtype=float)
    return float(np.sqrt(np.mean(z**2))) if len(z) else float("nan")


def summary(study: pd.DataFrame) -> pd.DataFrame:
    """Per c_t: designs, flagged, rms z of each metric and of all, share |z| > 3."""
    rows = []
    for c_t, g in study.groupby("c_t"):
        ok = g[g["status"] == "ok"]
        designs = g.drop_duplicates(["k_t", "speed_rpm", "L_t", "mass_ratio"])
        row = dict(
            c_t=c_t,
            designs=len(designs),
            flagged=int((designs["status"] != "ok").sum()),
            capture_a=float(designs["capture_a"].mean()),
            capture_b=float(designs["capture_b"].mean()),
        )
        for m in METRICS:
            row["rms_" + m] = rms(ok.loc[ok["metric"] == m, "z"])
        row["rms_all"] = rms(ok["z"])
        row["share_over_3"] = float(np.mean(np.abs(ok["z"]) > 3)) if len(ok) else float("nan")
        rows.append(row)
    return pd.DataFrame(rows)


def cost_table(study: pd.DataFrame, eval_cycles: int = 10, options=(5, 10, 20, 40)) -> pd.DataFrame:
    """Standard error per second of integration (docs/convergence.md, "Replicates"), per
    c_t, for other eval_cycles E, from the study's default runs: a replicate's mean has
    the variance V(E) = w^2 E0 / E + tau^2 (w^2 its within-window variance at the
    study's E0, tau^2 = max(0, sd_starts^2 - w^2) what the starts add) and costs
    C(E) = W + 2 E cycles (W the warm-up before its check window: warmup_used - E0, the
    rest its check window and window; a GPU second integrates a fixed number of
    design-cycles at a speed), so k replicates give se^2 = V / k for k C cycles:
    se^2 x cost = V(E) C(E), whatever k. The table gives its median over the ok designs
    relative to E0, per metric mean."""
    ok = study[study["status"] == "ok"].copy()
    k = ok["k_a"].iloc[0] if "k_a" in ok else 8
    w2 = ok["within_a"] ** 2 * k  # one replicate's within-window variance at E0
    tau2 = np.fmax(ok["sd_starts_a"] ** 2 - w2, 0.0)
    warm = ok["warmup_a"] - eval_cycles
    base = (w2 + tau2) * (warm + 2 * eval_cycles)
    rows = []
    for c_t, g in ok.assign(w2=w2, tau2=tau2, warm=warm, base=base).groupby("c_t"):
        row = {"c_t": c_t, "warm-up before the check [cycles]": float(g["warm"].median())}
        for e in options:
            product = (g["w2"] * eval_cycles / e + g["tau2"]) * (g["warm"] + 2 * e)
            row[f"E = {e}"] = float(np.median(product / g["base"]))
        rows.append(row)
    return pd.DataFrame(rows)


def markdown(table: pd.DataFrame) -> str:
    """A Markdown table, numbers to 3 significant digits."""

    def cell(v) -> str:
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    head = "| " + " | ".join(table.columns) + " |"
    rule = "|" + "---|" * len(table.columns)
    rows = ["| " + " | ".join(cell(v) for v in row) + " |" for row in table.itertuples(index=False)]
    return "\n".join([head, rule, *rows])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reduced", action="store_true", help="3 stiffnesses instead of 6 (168 designs; CI's size)")
    ap.add_argument(
        "--replicates", type=int, default=None, help="starts of the default estimate (default: the config's)"
    )
    ap.add_argument("--eval-cycles", type=int, default=None)
    ap.add_argument("--decay-times", type=float, default=None, help="A's warmup_decay_times (default: the config's)")
    ap.add_argument("--max-warmup", type=int, default=None, help="A's max_warmup_cycles (default: the config's)")
    ap.add_argument("--long-warmup", type=int, default=LONG_WARMUP, help="B's warm-up cycles")
    ap.add_argument("--save", type=Path, default=None, help="write every comparison here (Parquet)")
    ap.add_argument("--seed", type=int, default=None, help="[solver] start_seed (default: the config's)")
    ap.add_argument("--out", type=Path, default=None, help="write the table as Markdown here")
    args = ap.parse_args(argv)
    k = args.replicates or Config().solver.replicates
    asked = dict(
        eval_cycles=args.eval_cycles,
        warmup_decay_times=args.decay_times,
        max_warmup_cycles=args.max_warmup,
        start_seed=args.seed,
    )
    solver = {key: v for key, v in asked.items() if v is not None}
    t0 = time.perf_counter()
    study = calibration(args.reduced, k, args.long_warmup, **solver)
    if args.save:
        study.to_parquet(args.save)
    costs = cost_table(study, args.eval_cycles or Config().solver.eval_cycles)
    table = summary(study)
    ok = study[study["status"] == "ok"]
    text = markdown(table)
    lines = [
        text,
        "",
        f"replicates {k}, {solver or 'default solver'}, B after {args.long_warmup} cycles: all ok designs rms z "
        f"{rms(ok['z']):.2f}, |z| > 3 in {100 * np.mean(np.abs(ok['z']) > 3):.1f} % of {len(ok)} comparisons; "
        f"{time.perf_counter() - t0:.0f} s",
    ]
    lines += [
        "",
        "se^2 x cost against eval_cycles (median over ok designs, relative to the study's):",
        "",
        markdown(costs),
    ]
    print("\n".join(lines))
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
