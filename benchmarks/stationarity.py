"""Are the reported statistics honest for every design? The calibration study behind the
warm-up rule and the standard errors (docs/convergence.md, "Warm-up until stationary").

For absorber designs over k_t x c_t at two engine speeds, one run with the default
solver decides each design's warm-up and reports its window's means and standard errors
(window A). The same designs are then integrated for longer with a fixed horizon (the
same trajectories, bit for bit: checked), and the next eval_cycles cycles after window A
give a second, disjoint estimate (window B) with the same estimator. If the design is
stationary and the standard errors honest, z = (mean_A - mean_B) / sqrt(se_A^2 + se_B^2)
has rms 1. The same z for the old rule (3 warm-up cycles, standard errors std/sqrt(n))
is shown beside it.

    python benchmarks/stationarity.py [--reduced] [--seed S] [--out docs/stationarity_table.md]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pistonnes.config import Config  # noqa: E402
from pistonnes.drive.tables import OperatingPoint, build_drive  # noqa: E402
from pistonnes.kernels.series import DETECT_PISTON  # noqa: E402
from pistonnes.model.layout import MEAN, ONE_PENDULUM, S_STATIONARY, S_WARMUP, SE, SERIES, P, stat_column  # noqa: E402
from pistonnes.solver.host import available_cores  # noqa: E402
from pistonnes.solver.runner import Batch, design_row, integrate  # noqa: E402
from tests.helpers import drawn_starts  # noqa: E402
from tests.reference import series_numpy  # noqa: E402

METRICS = DETECT_PISTON  # the metrics the check watches (the metrics table's): the table
ALSO = ("impacts_top", "impacts_bottom")
SERIES_COLUMN = {name: SERIES.index(name) for name in METRICS + ALSO}
C_T = (0.0, 0.0025, 0.005, 0.01, 0.02, 0.045)


def design_set(reduced: bool) -> tuple[np.ndarray, tuple[float, ...], tuple[float, ...]]:
    """(k_t values, c_t values, speeds): >= 100 designs spanning c_t 0-0.045, k_t 10-110."""
    k_t = np.linspace(10.0, 110.0, 11 if reduced else 21)
    return k_t, C_T, (3500.0, 4000.0)


def _run(params: np.ndarray, drive, solver, keep_series: bool, initial: np.ndarray | None):
    """integrate() on the CPU, the designs split over the cores."""
    parts = np.array_split(np.arange(len(params)), min(available_cores(), len(params)))
    with cf.ThreadPoolExecutor(len(parts)) as pool:
        futures = [
            pool.submit(
                integrate,
                Batch(params[p], np.zeros(len(p), np.int64), (drive,), None if initial is None else initial[p]),
                solver,
                ONE_PENDULUM,
                "cpu",
                None,
                None,
                None,
                keep_series,
            )
            for p in parts
        ]
        results = [f.result() for f in futures]
    return results


def calibration(reduced: bool = True, cfg: Config | None = None, start_seed: int | None = None) -> pd.DataFrame:
    """One row per design and metric: speed, k_t, c_t, stationary, warmup_used, the z of
    windows A and B (``z``), and the old rule's z (``z_old``). Every design starts from
    MODEL.md's start, or with ``start_seed`` from a start of its own drawn as the
    replicates' are (tests/helpers.drawn_starts: the tests' realisations)."""
    cfg = cfg or Config()
    solver = cfg.solver
    n = solver.eval_cycles
    horizon = solver.max_cycles + n  # window B of the latest possible window A
    fixed = dataclasses.replace(solver, warmup_cycles=0, eval_cycles=horizon, max_warmup_cycles=0)
    k_ts, c_ts, speeds = design_set(reduced)
    rows = []
    per_speed = len(k_ts) * len(c_ts)
    starts = None
    if start_seed is not None:
        starts = drawn_starts(np.full(len(speeds) * per_speed, cfg.piston.clearance), start_seed)
    for j, rpm in enumerate(speeds):
        initial = None if starts is None else starts[j * per_speed : (j + 1) * per_speed]
        c = cfg.replace(**{"speed.speed_rpm": rpm})
        drive = build_drive(OperatingPoint.from_config(c), solver.dt, horizon)
        params = np.repeat(design_row(c)[None, :], len(k_ts) * len(c_ts), axis=0)
        params[:, P["k_t"]] = np.repeat(k_ts, len(c_ts))
        params[:, P["c_t"]] = np.tile(c_ts, len(k_ts))
        decided = _run(params, drive, solver, True, initial)
        long = _run(params, drive, fixed, True, initial)
        stats = np.concatenate([r.stats for r in decided])
        flags = np.concatenate([r.flags for r in decided])
        short_series = [s for r in decided for s in r.series]
        series = np.concatenate([r.series for r in long])
        for i in range(len(params)):
            if flags[i] != 0:
                continue
            ran = short_series[i]
            ran = ran[: int(stats[i, S_WARMUP]) + n]
            if not np.array_equal(ran, series[i, : len(ran)]):
                raise SystemExit(f"design {i} at {rpm} rpm: the longer run is not the same trajectory")
            w = int(stats[i, S_WARMUP])
            b = series_numpy.window_stats(series[i], w + n, n, checked=True)
            a_old = series_numpy.window_stats(series[i], solver.warmup_cycles, n, checked=False)
            b_old = series_numpy.window_stats(series[i], solver.warmup_cycles + n, n, checked=False)
            for name in METRICS + ALSO:
                m = SERIES_COLUMN[name]
                mean_a, se_a = stats[i, stat_column(name, MEAN)], stats[i, stat_column(name, SE)]
                mean_b, _, se_b = b[m]
                (ma, sa, _), (mb, sb, _) = a_old[m], b_old[m]
                rows.append(
                    dict(
                        speed_rpm=rpm,
                        k_t=params[i, P["k_t"]],
                        c_t=params[i, P["c_t"]],
                        metric=name,
                        stationary=stats[i, S_STATIONARY] == 1.0,
                        warmup_used=w,
                        z=_z(mean_a, mean_b, np.hypot(se_a, se_b)),
                        z_old=_z(ma, mb, np.hypot(sa, sb) / np.sqrt(n)),
                    )
                )
    return pd.DataFrame(rows)


def _z(a: float, b: float, se: float) -> float:
    if se > 0:
        return (a - b) / se
    return 0.0 if a == b else np.copysign(np.inf, a - b)


def rms(z: pd.Series) -> float:
    z = z.to_numpy(dtype=float)
    return float(np.sqrt(np.mean(np.where(np.isfinite(z), z, np.nan) ** 2))) if len(z) else float("nan")


def summary(df: pd.DataFrame) -> pd.DataFrame:
    """Per c_t: designs, unsettled, mean warm-up, and over the stationary designs the rms
    of z (severity and energy) and the share of |z| > 3, beside the old rule's."""
    out = []
    for ct, g in df.groupby("c_t"):
        designs = g.drop_duplicates(["speed_rpm", "k_t"])
        st = g[g["stationary"] & g["metric"].isin(METRICS)]
        old = g[g["metric"].isin(METRICS)]
        counts = g[g["stationary"] & g["metric"].isin(ALSO)]
        out.append(
            dict(
                c_t=ct,
                designs=len(designs),
                unsettled=int((~designs["stationary"]).sum()),
                mean_warmup=designs["warmup_used"].mean(),
                **{f"rms_{m}": rms(st[st["metric"] == m]["z"]) for m in METRICS},
                rms_all=rms(st["z"]),
                over3=float(np.mean(np.abs(st["z"]) > 3)),
                rms_impacts=rms(counts["z"]),
                rms_old=rms(old["z_old"]),
                over3_old=float(np.mean(np.abs(old["z_old"]) > 3)),
            )
        )
    return pd.DataFrame(out)


def markdown(table: pd.DataFrame, df: pd.DataFrame, seconds: float) -> str:
    st = df[df["stationary"] & df["metric"].isin(METRICS)]
    lines = [
        "| c_t [N m s/rad] | designs | unsettled | mean warm-up [cycles] | rms z severity_top | rms z severity_bottom | rms z energy | rms z, the three | share |z| > 3 | rms z impacts | old rule: rms z | old rule: share |z| > 3 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table.itertuples():
        lines.append(
            f"| {r.c_t:g} | {r.designs} | {r.unsettled} | {r.mean_warmup:.1f} | {r.rms_severity_top:.2f} | {r.rms_severity_bottom:.2f} | "
            f"{r.rms_energy:.2f} | {r.rms_all:.2f} | {100 * r.over3:.1f} % | {r.rms_impacts:.2f} | {r.rms_old:.2f} | {100 * r.over3_old:.1f} % |"
        )
    lines.append("")
    lines.append(
        f"All stationary designs: rms z {rms(st['z']):.2f}, |z| > 3 in {100 * np.mean(np.abs(st['z']) > 3):.1f} % "
        f"of {len(st)} comparisons; {int((~df.drop_duplicates(['speed_rpm', 'k_t', 'c_t'])['stationary']).sum())} unsettled designs; {seconds:.0f} s."
    )
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reduced", action="store_true", help="11 stiffnesses instead of 21 (the CI size)")
    ap.add_argument(
        "--seed", type=int, help="start each design from a start drawn from this seed (default: MODEL.md's)"
    )
    ap.add_argument("--out", help="write the table (markdown) here")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    df = calibration(reduced=args.reduced, start_seed=args.seed)
    text = markdown(summary(df), df, time.perf_counter() - t0)
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
