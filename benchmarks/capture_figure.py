"""One design, two starts: the pendulum locks from one and not from the other (NES
capture; docs/model.md, "NES capture"; the figure docs/model/capture.png).

A lightly damped pendulum absorber has more than one long-run behaviour, and which one a
run ends in depends on where it starts. This script integrates one design from two of
the starts ``[solver] replicates`` draws (pistonnes.solver.starts, start_seed 1 and
start_angle 0.2 rad: the defaults) with a fixed horizon of CYCLES engine cycles, and
draws each start's per-cycle peak pendulum angle and skirt-top severity, the cycles the
lock rule (kernels/lock.py) calls locked filled, beside the 2-DOF piston's severity
from the same start. It takes about ten seconds on one CPU core.

``--orbits`` classes the runs of 49 lightly damped designs by the period of the orbit
they end in (docs/model.md, "NES capture": the lock rule sees period 1 only).
``--search`` is how the design was found: a few lightly damped designs (k_t 20-90 N
m/rad^3, c_t 0.0015-0.005 N m s/rad, 3000 and 4200 rpm), each from REPLICATES starts,
printed with the cycle each start's pendulum locked at (or - where it never did): a
design with both is one whose capture probability is neither 0 nor 1 (a few minutes).

    python benchmarks/capture_figure.py [--out docs/model/capture.png] [--search | --orbits] [--speeds ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pistonnes.config import Config  # noqa: E402
from pistonnes.drive.tables import OperatingPoint, build_drive  # noqa: E402
from pistonnes.kernels.lock import LOCK_FLOOR, LOCK_RUN, LOCK_TOLERANCE, locked_cycles  # noqa: E402
from pistonnes.model.layout import BASELINE, ONE_PENDULUM, SERIES, P  # noqa: E402
from pistonnes.solver.runner import Batch, design_row, integrate  # noqa: E402
from pistonnes.solver.starts import replicate_initial  # noqa: E402

CYCLES = 100  # engine cycles from the start, all kept (a fixed horizon: no early stop)
REPLICATES = 8  # starts drawn per design, as [solver] replicates = 8 would
LATE = 50  # the figure's severity means are over the last LATE cycles
# found with --search --cycles 200 --speeds 4200 --c-t 0.003 0.004 0.005: at 4200 rpm,
# k_t = 90 and c_t = 0.003 has capture probability 0.88 after 200 cycles (7 of the 8
# starts locked by cycle 26 and at the end; start 5 never locked; bore margin 13.8 mm)
DESIGN = {"speed_rpm": 4200.0, "k_t": 90.0, "c_t": 0.003}
STARTS = (2, 5)  # of the 8 drawn: start 2 locks after 11 cycles, start 5 not in 200
GAMMA, SEVERITY, EXCURSION = (SERIES.index(name) for name in ("gamma_peak", "severity_top", "excursion"))


def _config(speed_rpm: float, cycles: int = CYCLES) -> Config:
    cfg = Config().replace(**{"speed.speed_rpm": speed_rpm})
    # a fixed warm-up of cycles - eval_cycles: every design runs the whole horizon
    solver = dataclasses.replace(cfg.solver, warmup_cycles=cycles - 10, max_warmup_cycles=cycles - 10, eval_cycles=10)
    return dataclasses.replace(cfg, solver=solver)


def run(speed_rpm: float, designs: list[tuple[float, float]], starts: int, model=ONE_PENDULUM, cycles: int = CYCLES):
    """Per-cycle series [len(designs) * starts, cycles, n_series] of (k_t, c_t) designs at
    ``speed_rpm``, each from start 0..starts-1 of pistonnes.solver.starts (row i starts + r:
    start r of design i), and the starts [starts, 6]."""
    cfg = _config(speed_rpm, cycles)
    s = cfg.solver
    drive = build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles)
    params = np.repeat(design_row(cfg)[None, :], len(designs) * starts, axis=0)
    for i, (k_t, c_t) in enumerate(designs):
        params[i * starts : (i + 1) * starts, P["k_t"]] = k_t
        params[i * starts : (i + 1) * starts, P["c_t"]] = c_t
    clearance = np.full(len(designs), cfg.piston.clearance)
    initial = replicate_initial(clearance, None, starts, s.start_seed, 0, s.start_angle, False)
    batch = Batch(params, np.zeros(len(params), np.int64), (drive,), initial=initial)
    res = integrate(batch, s, model, "cpu", keep_series=True)
    return res.series.astype(np.float64), initial[:starts]


def first_lock(series: np.ndarray) -> int | None:
    """The first locked cycle of one run's series, None where it never locked."""
    locked = locked_cycles(series[:, GAMMA])
    return int(np.argmax(locked)) if locked.any() else None


def search(speeds: list[float], k_t: list[float], c_t: list[float], cycles: int) -> None:
    designs = [(k, c) for k in k_t for c in c_t]
    half_bore = 0.5 * Config().engine.bore
    for speed in speeds:
        t0 = time.perf_counter()
        series, _ = run(speed, designs, REPLICATES, cycles=cycles)
        print(
            f"{speed:g} rpm, {cycles} cycles ({time.perf_counter() - t0:.0f} s): first locked cycle of starts 0..{REPLICATES - 1}"
        )
        for i, (k, c) in enumerate(designs):
            rows = series[i * REPLICATES : (i + 1) * REPLICATES]
            firsts = [first_lock(row) for row in rows]
            ends = [bool(locked_cycles(row[:, GAMMA])[-1]) for row in rows]
            margin = half_bore - rows[:, :, EXCURSION].max()  # [m]; < 0: outside the bore
            cells = " ".join(f"{'-' if f is None else f:>3}" for f in firsts)
            print(
                f"  k_t {k:5g}  c_t {c:<7g} {cells}   capture probability {np.mean(ends):.2f}, "
                f"bore margin {margin * 1e3:+.1f} mm"
            )


def _repeats(g: np.ndarray, lag: int) -> float:
    """Share of the cycles whose peak angle is within LOCK_TOLERANCE of the one ``lag``
    cycles before (lag 1: the lock rule's step)."""
    return float(np.mean(np.abs(g[lag:] - g[:-lag]) <= LOCK_TOLERANCE * np.maximum(g[lag:], g[:-lag])))


def orbits(speeds: list[float], cycles: int = 200, last: int = 60) -> None:
    """What the lightly damped designs end in: 7 k_t x 7 c_t designs (k_t 20-90, c_t
    0.0015-0.005) from REPLICATES starts each, ``cycles`` cycles; each run's last ``last``
    cycles classed by the smallest period p (1-4 cycles) at which its peak angle repeats
    (within LOCK_TOLERANCE, in 95 % of them; p = 1 is what the lock rule sees), else
    irregular (which includes a run that locks or unlocks within them), with its mean
    skirt-top severity over them against the 2-DOF piston's from the same start. About a
    minute a speed on one core."""
    k_t = (20.0, 30.0, 40.0, 50.0, 65.0, 80.0, 90.0)
    c_t = (0.0015, 0.002, 0.0025, 0.003, 0.0035, 0.004, 0.005)
    designs = [(k, c) for k in k_t for c in c_t]
    for speed in speeds:
        series, _ = run(speed, designs, REPLICATES, cycles=cycles)
        base, _ = run(speed, designs[:1], REPLICATES, BASELINE, cycles=cycles)  # the same for every design
        two_dof = base[:, -last:, SEVERITY].mean(axis=1)
        ratios: dict[str, list[float]] = {}
        for i in range(len(series)):
            g = series[i, -last:, GAMMA]
            period = next((p for p in (1, 2, 3, 4) if _repeats(g, p) >= 0.95), None)
            name = f"period {period}" if period else "irregular"
            if g.max() < LOCK_FLOOR:
                name = "below the floor"
            ratios.setdefault(name, []).append(series[i, -last:, SEVERITY].mean() / two_dof[i % REPLICATES])
        print(f"{speed:g} rpm, {len(series)} runs of {cycles} cycles, their last {last}:")
        for name, r in sorted(ratios.items()):
            print(
                f"  {name:16s} {len(r):4d} runs, severity top / 2-DOF's: median {np.median(r):.2f} "
                f"({np.min(r):.2f} to {np.max(r):.2f})"
            )


def draw(out: Path) -> None:
    from matplotlib.figure import Figure

    speed, k_t, c_t = DESIGN["speed_rpm"], DESIGN["k_t"], DESIGN["c_t"]
    t0 = time.perf_counter()
    series, initial = run(speed, [(k_t, c_t)], REPLICATES)
    base, _ = run(speed, [(k_t, c_t)], REPLICATES, BASELINE)  # the same starts' eccentricities
    print(f"integrated in {time.perf_counter() - t0:.1f} s")
    cycle = np.arange(CYCLES)
    late = cycle >= CYCLES - LATE  # where the severities' means are taken
    fig = Figure(figsize=(9, 6.4), dpi=130, layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    colours = ("tab:red", "tab:purple")
    clearance = _config(speed).piston.clearance
    for colour, r in zip(colours, STARTS, strict=True):
        gamma, severity = series[r, :, GAMMA], series[r, :, SEVERITY]
        locked = locked_cycles(gamma)
        e_t, e_b, g0 = initial[r, :3]
        lock = first_lock(series[r])
        how = f"locked from cycle {lock}" if lock is not None else f"not locked in {CYCLES} cycles"
        label = f"start {r}: e_t = {e_t / clearance:+.2f} c, e_b = {e_b / clearance:+.2f} c, γ = {g0:+.3f} rad ({how})"
        top.plot(cycle, np.degrees(gamma), "-", color=colour, lw=0.9, alpha=0.7, label=label)
        bottom.plot(cycle, severity, "-", color=colour, lw=0.9, alpha=0.7)
        for ax, y in ((top, np.degrees(gamma)), (bottom, severity)):
            ax.plot(cycle[locked], y[locked], "o", color=colour, ms=3.5)
            ax.plot(cycle[~locked], y[~locked], "o", color=colour, mfc="white", ms=3.5)
        mean = severity[late].mean()
        bottom.hlines(
            mean, cycle[late][0], cycle[-1], color=colour, ls="--", lw=1.4, zorder=4, label=f"start {r}: {mean:.0f}"
        )
    two_dof = base[list(STARTS)][:, :, SEVERITY]
    for y in two_dof:
        bottom.plot(cycle, y, "-", color="0.6", lw=0.6, zorder=1)
    mean = two_dof[:, late].mean()
    bottom.hlines(
        mean,
        cycle[late][0],
        cycle[-1],
        color="0.3",
        ls=":",
        lw=2.2,
        zorder=3,
        label=f"2-DOF piston, same starts: {mean:.0f}",
    )
    top.set_ylabel("peak pendulum angle [deg]")
    bottom.set_ylabel("severity top $S_t$ [m/s²]")
    bottom.set_xlabel("engine cycle from the start (720° each)")
    bottom.set_xlim(-0.5, CYCLES - 0.5)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    top.legend(loc="lower right", fontsize=7, framealpha=0.9)
    bottom.legend(
        loc="upper left",
        fontsize=7,
        framealpha=0.9,
        ncol=3,
        title=f"mean over the last {LATE} cycles [m/s²]",
        title_fontsize=7,
    )
    top_y = bottom.get_ylim()
    bottom.set_ylim(top_y[0], top_y[1] + 0.25 * (top_y[1] - top_y[0]))  # room for the legend
    fig.suptitle(
        f"One design, two starts: k_t = {k_t:g} N m/rad³, c_t = {c_t:g} N m s/rad, μ = 0.125, {speed:g} rpm",
        fontsize=11,
    )
    fig.supxlabel(
        f"Filled markers: locked cycles (the pendulum's per-cycle peak angle within {LOCK_TOLERANCE:.1%} of the "
        f"cycle before's for {LOCK_RUN} cycles, above {LOCK_FLOOR * 1e3:g} mrad: kernels/lock.py); open: not locked. "
        "Grey: the 2-DOF piston from the same two starts. Starts drawn as [solver] replicates draws them (start_seed 1, "
        "start_angle 0.2 rad); c: the radial clearance.",
        fontsize=8,
        color="0.25",
        wrap=True,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "model" / "capture.png")
    parser.add_argument("--search", action="store_true", help="look for a design whose starts disagree")
    parser.add_argument("--speeds", type=float, nargs="+", default=[3000.0, 4200.0], help="--search: speeds [rpm]")
    parser.add_argument("--k-t", type=float, nargs="+", default=[20.0, 40.0, 65.0, 90.0], help="--search: k_t values")
    parser.add_argument("--c-t", type=float, nargs="+", default=[0.0015, 0.0025, 0.005], help="--search: c_t values")
    parser.add_argument("--cycles", type=int, default=CYCLES, help="--search: engine cycles from the start")
    parser.add_argument("--orbits", action="store_true", help="class the runs of 49 designs by their orbit's period")
    args = parser.parse_args()
    if args.orbits:
        orbits(args.speeds)
    elif args.search:
        search(args.speeds, args.k_t, args.c_t, args.cycles)
    else:
        draw(args.out)


if __name__ == "__main__":
    main()
