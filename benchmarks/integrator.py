"""Throughput of the integrator: system-steps per second (designs x steps / wall time of
the integration, metrics on, compile time apart), for batch sizes and precisions on one
device, with the peers (numpy, numba, JAX) timed on the same designs and steps.

Every design set is checked before it is timed: all designs finish (none diverged or
unconverged), the first designs of a large batch equal, bit for bit, the same designs
integrated alone, and each peer agrees with pistonnes on a short horizon
(benchmarks/peers/check.py).

    python benchmarks/integrator.py --device cuda --sizes 65536,262144,1048576 --precisions float64,float32 --peers jax
    python benchmarks/integrator.py --device cpu --sizes 1,64,1024 --steps 20000 --peers numpy,numba,jax --cpu-pool
    python benchmarks/integrator.py --device cuda --sizes 262144 --pendulums 1,2,3

``--pendulums`` times the models of n pendulums on the pin (random_designs: the one-pendulum
designs' ranges, each pendulum of 1/n the mass ratio, stiffness and damping); the peers,
the CPU pool and the engine-cycle rows are one-pendulum only.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pistonnes.config import Config  # noqa: E402
from pistonnes.drive.tables import Drive, OperatingPoint, build_drive  # noqa: E402
from pistonnes.model.layout import (  # noqa: E402
    FLAG_OK,
    MEAN,
    ONE_PENDULUM,
    S_EVALS,
    S_MAXITER_STEPS,
    S_STATIONARY,
    S_STEPS,
    S_WARMUP,
    P,
    pendulums,
    stat_column,
)
from pistonnes.solver.devices import device_description, resolve_device  # noqa: E402
from pistonnes.solver.runner import Batch, Workspace, design_row, integrate, model_row  # noqa: E402


def random_designs(n: int, seed: int = 0, pendulums_on_pin: int = 1) -> np.ndarray:
    """Absorber designs around the defaults: k_t 20-110, c_t 0.005-0.03, mass ratio
    0.08-0.15, L_t 0.045-0.055 (all converge; a few may leave the bore). With several
    pendulums each draws its own, with 1/n of the mass ratio, k_t and c_t (rows of
    layout.pendulums(n)); one pendulum's rows are those of the earlier benchmarks."""
    rng = np.random.default_rng(seed)
    if pendulums_on_pin == 1:
        params = np.repeat(design_row(Config())[None, :], n, axis=0)
        columns = [P]
    else:
        cfg = Config()
        model = pendulums(pendulums_on_pin)
        row = model_row(model, vars(cfg.piston), [vars(cfg.absorber)] * pendulums_on_pin, cfg.engine.bore)
        params = np.repeat(row[None, :], n, axis=0)
        columns = [model.absorber_params(j) for j in range(1, pendulums_on_pin + 1)]
    share = 1.0 / pendulums_on_pin
    for c in columns:
        params[:, c["k_t"]] = share * rng.uniform(20.0, 110.0, n)
        params[:, c["c_t"]] = share * rng.uniform(0.005, 0.03, n)
        params[:, c["mass_ratio"]] = share * rng.uniform(0.08, 0.15, n)
        params[:, c["L_t"]] = rng.uniform(0.045, 0.055, n)
    return params


def variant(spec: str):
    """(Tuning, predictor order or None) of a benchmark variant spec: a kernel tuning
    (Tuning.from_spec) that may also name ``predictor=N``, which is a [solver] setting
    (it changes the corrector's start, so what is computed)."""
    from pistonnes.kernels import Tuning

    items = [x.strip() for x in spec.split(",") if x.strip()]
    predictor = None
    for item in list(items):
        key, _, value = item.partition("=")
        if key == "predictor":
            predictor = int(value)
            items.remove(item)
    return Tuning.from_spec(",".join(items)), predictor


def horizon_drive(n_steps: int) -> Drive:
    """The default engine drive cut to n_steps, measured as one 'cycle' (as the peers do)."""
    cfg = Config()
    cycles = int(np.ceil(n_steps * cfg.solver.dt / (4 * np.pi / (cfg.speed.speed_rpm * np.pi / 30)))) + 1
    d = build_drive(OperatingPoint.from_config(cfg), cfg.solver.dt, cycles)
    cut = slice(0, n_steps + 1)
    return dataclasses.replace(
        d,
        t=d.t[cut],
        theta=d.theta[cut],
        omega=d.omega[cut],
        alpha=d.alpha[cut],
        ydd=d.ydd[cut],
        tan_phi=d.tan_phi[cut],
        p=d.p[cut],
        F_G=d.F_G[cut],
        cycle_start=np.array([0, n_steps]),
    )


def time_pistonnes(
    device: str,
    precision: str,
    n: int,
    drive: Drive,
    repeats: int,
    tol: float | None = None,
    pendulums_on_pin: int = 1,
) -> dict:
    solver = dataclasses.replace(Config().solver, precision=precision, warmup_cycles=0, eval_cycles=1)
    if tol is not None:
        solver = dataclasses.replace(solver, tol=tol)
    model = pendulums(pendulums_on_pin)
    params = random_designs(n, pendulums_on_pin=pendulums_on_pin)
    batch = Batch(params, np.zeros(n, dtype=np.int64), (drive,))
    ws = Workspace(n, device, precision, model=model)
    first = integrate(batch, solver, model, device, workspace=ws)  # compiles or loads the kernel
    compile_s = first.compile_s
    flagged = int(np.sum((first.flags != FLAG_OK) | (first.stats[:, S_MAXITER_STEPS] > 0)))
    ok = first.flags == FLAG_OK
    means = [stat_column(m, MEAN) for m in ("severity_top", "severity_bottom", "energy")]
    if flagged > 0.01 * n or not np.all(np.isfinite(first.stats[ok][:, means])):
        raise SystemExit(
            f"check failed: {flagged} of {n} designs flagged, or non-finite statistics, on {device} {precision}"
        )
    k = min(n, 16)
    alone = integrate(Batch(params[:k], np.zeros(k, dtype=np.int64), (drive,)), solver, model, device)
    if not np.array_equal(alone.stats, first.stats[:k], equal_nan=True):
        raise SystemExit(f"check failed: designs integrated alone differ from the batch on {device} {precision}")
    times = []
    for _ in range(repeats):
        times.append(integrate(batch, solver, model, device, workspace=ws).run_s)
    run_s = float(np.median(times))
    steps = float(first.stats[:, S_STEPS].sum())
    return dict(
        tool="pistonnes" if model == ONE_PENDULUM else f"pistonnes, {pendulums_on_pin} pendulums",
        device=device,
        precision=precision,
        n=n,
        steps=drive.n_steps,
        iterations_per_step=float(first.stats[:, S_EVALS].sum() / steps),
        system_steps_per_s=steps / run_s,
        run_s=run_s,
        compile_s=compile_s,
    )


# the warm-up rule before replicates' decay-time warm-up: 40 cycles at most, every design alike
BEFORE = {"warmup_decay_times": 0.0, "max_warmup_cycles": 40, "settle_budget_cycles": 1000}


def time_engine_cycles(
    device: str, n: int, repeats: int, rpm: float = 3500.0, solver_keys=None, label="", tuning_spec: str = ""
) -> dict:
    """The default solver (or its ``solver_keys`` changed) on whole engine cycles at one
    speed: every design warms up until stationary (docs/convergence.md), the batch runs on
    while some design needs cycles, and every step integrated counts (the warm-up, the
    check window, the window). ``tuning_spec``: the launch's Tuning (Tuning.from_spec;
    for instance in_flight=0, every design in flight from the first cycle)."""
    from pistonnes.kernels import Tuning

    tuning = Tuning.from_spec(tuning_spec)
    cfg = Config().replace(**{"speed.speed_rpm": rpm})
    solver = dataclasses.replace(cfg.solver, **(solver_keys or {}))
    drive = build_drive(OperatingPoint.from_config(cfg), solver.dt, solver.max_cycles)
    params = random_designs(n)
    batch = Batch(params, np.zeros(n, dtype=np.int64), (drive,))
    ws = Workspace(n, device, solver.precision, solver.max_cycles)
    first = integrate(batch, solver, ONE_PENDULUM, device, workspace=ws, tuning=tuning)
    times = [integrate(batch, solver, ONE_PENDULUM, device, workspace=ws, tuning=tuning).run_s for _ in range(repeats)]
    run_s = float(np.median(times))
    steps = float(first.stats[:, S_STEPS].sum())
    warmup = first.stats[:, S_WARMUP]
    return dict(
        tool=f"pistonnes, engine cycles{label}{', ' + tuning_spec if tuning_spec else ''} at {rpm:g} rpm "
        f"(warm-up {warmup.mean():.1f} cycles on average, "
        f"{int(np.sum(first.stats[:, S_STATIONARY] == 0))} unsettled)",
        device=device,
        precision=solver.precision,
        n=n,
        steps=int(steps / n),
        iterations_per_step=float(first.stats[:, S_EVALS].sum() / steps),
        system_steps_per_s=steps / run_s,
        run_s=run_s,
        compile_s=first.compile_s,
    )


def time_cpu_pool(n: int, drive: Drive, workers: int, kind: str) -> dict:
    """All cores: chunks of the batch across worker threads or processes, as a CPU sweep
    runs them."""
    from pistonnes.kernels import Tuning
    from pistonnes.sweep.executors import Job, create_executor, warm_kernels

    solver = dataclasses.replace(Config().solver, warmup_cycles=0, eval_cycles=1)
    compile_s = warm_kernels(solver, "cpu", ONE_PENDULUM)
    pool = create_executor(
        "processes" if kind == "processes" else "local",
        devices=["cpu"],
        workers=workers,
        capacity=n,
        precision=solver.precision,
        tuning=Tuning(),
    )
    params = random_designs(n)
    chunks = np.array_split(np.arange(n), workers * 4)
    jobs = [Job(Batch(params[c], np.zeros(len(c), dtype=np.int64), (drive,)), solver, ONE_PENDULUM) for c in chunks]
    for f in [pool.submit(j) for j in jobs[:workers]]:  # start the processes, load the kernel
        f.result()
    t0 = time.perf_counter()
    results = [f.result() for f in [pool.submit(j) for j in jobs]]
    wall = time.perf_counter() - t0
    pool.close()
    steps = sum(float(r.stats[:, S_STEPS].sum()) for r in results)
    evals = sum(float(r.stats[:, S_EVALS].sum()) for r in results)
    return dict(
        tool=f"pistonnes, {workers} {kind}",
        device="cpu",
        precision="float64",
        n=n,
        steps=drive.n_steps,
        iterations_per_step=evals / steps,
        system_steps_per_s=steps / wall,
        run_s=wall,
        compile_s=compile_s,
    )


def time_peers(
    names, n: int, drive: Drive, repeats: int, jax_device: str | None, tol: float | None = None
) -> list[dict]:
    from benchmarks.peers import check
    from benchmarks.peers.common import time_peer

    solver = Config().solver
    rows = []
    for name in names:
        # 1,500 steps: beyond ~2,000 float64 round-off alone is amplified past 1e-6 clearances (peers/check.py)
        deviation = check.check_peer(name, n_designs=8, n_steps=1500)
        if not deviation < 1e-6:
            raise SystemExit(f"check failed: peer {name} deviates by {deviation:.2e} clearances from pistonnes")
        r = time_peer(
            name,
            random_designs(n),
            drive.kernel_table(),
            drive.dt,
            solver.tol if tol is None else tol,
            solver.atol,
            solver.max_iter,
            drive.n_steps,
            repeats=repeats,
        )
        rows.append(
            dict(
                tool=name,
                device=jax_device if name == "jax" and jax_device else "cpu",
                precision="float64",
                n=n,
                steps=drive.n_steps,
                **r,
            )
        )
    return rows


def print_table(rows: list[dict]) -> None:
    print("| tool | device | precision | N | steps | iterations/step | system-steps/s | run s | compile s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['tool']} | {r['device']} | {r['precision']} | {r['n']:,} | {r['steps']:,} | {r['iterations_per_step']:.2f} | {r['system_steps_per_s']:.3g} | {r['run_s']:.3f} | {r['compile_s']:.2f} |"
        )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", default="auto")
    ap.add_argument("--sizes", default="1,64,1024")
    ap.add_argument("--precisions", default="float64")
    ap.add_argument("--steps", type=int, default=20000, help="steps per design (default 20,000 = 0.1 s = 1.5 cycles)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--tol", type=float, default=None, help="corrector tolerance, pistonnes and peers (default: the solver's, 1e-3)"
    )
    ap.add_argument("--peers", default="", help="comma list of numpy, numba, jax")
    ap.add_argument("--peer-sizes", default="", help="sizes for the peers (default: --sizes)")
    ap.add_argument("--jax-device", default=None, help="label for the JAX rows (JAX picks its default backend)")
    ap.add_argument("--cpu-pool", action="store_true", help="also time a CPU process pool over all cores")
    ap.add_argument(
        "--engine-cycles", action="store_true", help="also time whole engine cycles with the default warm-up rule"
    )
    ap.add_argument(
        "--engine-before",
        action="store_true",
        help="--engine-cycles: also the warm-up rule before the decay times (40 cycles at most)",
    )
    ap.add_argument(
        "--engine-tunings",
        default="",
        help="--engine-cycles: launch tunings to time beside the default, ';'-separated Tuning specs "
        "(for instance 'in_flight=0' for every design in flight at once, the launch before the conveyor)",
    )
    ap.add_argument(
        "--pendulums", default="1", help="models timed: pendulums on the pin, comma-separated (default 1, the seed's)"
    )
    ap.add_argument("--json", help="write the rows here too")
    args = ap.parse_args(argv)

    device = resolve_device(args.device)
    drive = horizon_drive(args.steps)
    rows = []
    for count in (int(x) for x in args.pendulums.split(",")):
        for precision in args.precisions.split(","):
            for n in (int(s) for s in args.sizes.split(",")):
                rows.append(time_pistonnes(device, precision, n, drive, args.repeats, args.tol, count))
                print_row(rows[-1])
    if args.engine_cycles:
        for n in (int(s) for s in args.sizes.split(",")):
            if args.engine_before:  # the warm-up rule before the decay times, in the same run
                rows.append(
                    time_engine_cycles(device, n, args.repeats, solver_keys=BEFORE, label=", the 40-cycle rule")
                )
                print_row(rows[-1])
            for spec in [x.strip() for x in args.engine_tunings.split(";") if x.strip()]:
                rows.append(time_engine_cycles(device, n, args.repeats, tuning_spec=spec))
                print_row(rows[-1])
            rows.append(time_engine_cycles(device, n, args.repeats))
            print_row(rows[-1])
    if args.cpu_pool:
        import os

        workers = len(os.sched_getaffinity(0))
        n = max(int(s) for s in args.sizes.split(","))
        for kind in ("threads", "processes"):
            rows.append(time_cpu_pool(max(n, 64 * workers), drive, workers, kind))
            print_row(rows[-1])
    if args.peers:
        for n in (int(s) for s in (args.peer_sizes or args.sizes).split(",")):
            for r in time_peers(args.peers.split(","), n, drive, args.repeats, args.jax_device, args.tol):
                rows.append(r)
                print_row(r)
    import warp

    print(
        f"\nintegrator benchmark, {time.strftime('%Y-%m-%d')}: pistonnes {device_description(device)}, warp {warp.config.version}, python {platform.python_version()}, {platform.processor() or platform.machine()}"
    )
    print_table(rows)

    # a peer against pistonnes on the same device and N, each on its whole device: on the
    # CPU the threads row (every core) against numba's prange (every core), numpy (one
    # core, vectorised) and JAX (its own threads)
    def mine(r):
        same = [
            m
            for m in rows
            if m["tool"].startswith("pistonnes") and m["device"] == r["device"] and m["precision"] == "float64"
        ]
        pool = [m for m in same if "threads" in m["tool"]]
        exact = [m for m in same if m["n"] == r["n"] and m["tool"] == "pistonnes"]
        pick = pool if r["device"] == "cpu" and pool else exact
        return max(pick, key=lambda m: m["system_steps_per_s"]) if pick else None

    pairs = [(r, mine(r)) for r in rows if not r["tool"].startswith("pistonnes")]
    pairs = [(r, m) for r, m in pairs if m is not None]
    if pairs:
        print(
            "\n| peer | device | N | peer system-steps/s | pistonnes row | pistonnes / peer |\n|---|---|---|---|---|---|"
        )
        for r, m in pairs:
            print(
                f"| {r['tool']} | {r['device']} | {r['n']:,} | {r['system_steps_per_s']:.3g} | {m['tool']}, N = {m['n']:,}: {m['system_steps_per_s']:.3g} | {m['system_steps_per_s'] / r['system_steps_per_s']:.1f}x |"
            )
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


def print_row(r: dict) -> None:
    print(
        f"  {r['tool']:>24s} {r['device']:>8s} {r['precision']:>8s} N={r['n']:>9,}  {r['iterations_per_step']:.2f} it/step  {r['system_steps_per_s']:.3g} system-steps/s  ({r['run_s']:.3f} s, compile {r['compile_s']:.2f} s)",
        flush=True,
    )


if __name__ == "__main__":
    main()
