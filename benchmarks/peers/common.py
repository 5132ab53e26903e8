"""Shared inputs of the peers, and their timing.

Inputs, as every peer's ``run`` takes them:
- params [N, len(pistonnes.model.layout.PARAMS)] float64, SI, pistonnes' column order;
- drive_table [n_steps + 1, 3] float64: (ydd + g [m/s^2], tan_phi [-], F_G [N]) on
  t_n = n dt, from ``pistonnes.drive.tables.build_drive(...).kernel_table()``;
- dt [s], tol, atol, max_iter: the corrector of MODEL.md §5 as pistonnes runs it;
- n_steps: steps to integrate.

Metrics (one "cycle" covering the whole run): pistonnes' eleven per-cycle metrics
(layout.METRICS) then bore_min, accumulated at states 0 .. n_steps - 1, as pistonnes
does over a cycle [0, n_steps) (its state at a cycle's last boundary opens the next
cycle). So a peer and pistonnes run on the same truncated drive (:func:`engine_drive`,
one cycle of n_steps) produce the same numbers.

Timing from the command line (prints one Markdown row per peer):

    python -m benchmarks.peers.common --designs 4096 --steps 2000 --threads 2 \
        --peers numpy numba jax pistonnes
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import math
import os
import statistics
import time

import numpy as np

from pistonnes.config import Config, Solver
from pistonnes.drive.tables import Drive, OperatingPoint, build_drive
from pistonnes.model.layout import METRIC_NAMES as PISTONNES_METRICS
from pistonnes.model.layout import ONE_PENDULUM, S_EVALS, S_STEPS, P

PEERS = ("numpy", "numba", "jax")
METRIC_NAMES = PISTONNES_METRICS + ("bore_min",)
M = {name: i for i, name in enumerate(METRIC_NAMES)}
N_METRICS = len(METRIC_NAMES)
# pistonnes' corrector (kernels/corrector.py, since commit fb15fd1): after BRACKET_AFTER
# iterations an unconverged step brackets each acceleration component by the residual's
# sign and bisects; OPEN is the open bracket, BRACKET_OPEN the test that it has closed.
BRACKET_AFTER = 8
OPEN = 1.0e30
BRACKET_OPEN = 1.0e29
# pistonnes' default predictor: the quartic through a_n, ..., a_(n-4), evaluated at the
# next step, a_(n+1) ~ 5 a_n - 10 a_(n-1) + 10 a_(n-2) - 5 a_(n-3) + a_(n-4) (the weights
# of a fourth difference that vanishes; tests/test_peers.py checks them against the kernel's)
PREDICTOR_WEIGHTS = (5.0, -10.0, 10.0, -5.0, 1.0)
# The design parameters check_peer and the benchmarks vary around Config()'s defaults.
VARIED = ("k_t", "c_t", "mass_ratio", "L_t", "clearance")


def peer(name: str):
    """The module of peer ``name`` (numpy, numba or jax)."""
    if name not in PEERS:
        raise ValueError(f"unknown peer {name!r}: one of {PEERS}")
    return importlib.import_module(f"{__package__}.{name}_peer")


def base_row(cfg: Config | None = None) -> np.ndarray:
    from pistonnes.solver.runner import design_row

    return design_row(cfg or Config())


def random_designs(n: int, spread: float = 0.1, seed: int = 0, cfg: Config | None = None) -> np.ndarray:
    """[n, P] designs: Config()'s row with k_t, c_t, mass_ratio, L_t and clearance each
    scaled by an independent uniform factor in [1 - spread, 1 + spread]."""
    params = np.tile(base_row(cfg), (n, 1))
    rng = np.random.default_rng(seed)
    for name in VARIED:
        params[:, P[name]] *= 1.0 + spread * rng.uniform(-1.0, 1.0, n)
    return params


def engine_drive(n_steps: int, dt: float | None = None, cfg: Config | None = None) -> Drive:
    """The default operating point's drive (OperatingPoint.from_config) at step dt,
    built over enough 720-degree cycles and truncated to n_steps, as one cycle
    [0, n_steps]: pistonnes then integrates exactly n_steps and closes one cycle of
    metrics over states 0 .. n_steps - 1, like the peers."""
    cfg = cfg or Config()
    dt = cfg.solver.dt if dt is None else float(dt)
    op = OperatingPoint.from_config(cfg)
    drive = build_drive(op, dt, 1)
    if drive.n_steps < n_steps:
        drive = build_drive(op, dt, math.ceil(n_steps / drive.n_steps))
    cut = slice(0, n_steps + 1)
    arrays = {f: getattr(drive, f)[cut] for f in ("t", "theta", "omega", "alpha", "ydd", "tan_phi", "p", "F_G")}
    return dataclasses.replace(drive, **arrays, cycle_start=np.array([0, n_steps], dtype=np.int64))


def inputs(
    n_designs: int, n_steps: int, spread: float = 0.1, seed: int = 0, cfg: Config | None = None, **solver_changes
) -> dict:
    """Keyword arguments of a peer's run(): random designs, the default drive, and the
    solver of Config() (dt, tol, atol, max_iter) with ``solver_changes``."""
    cfg = cfg or Config()
    s = dataclasses.replace(cfg.solver, **solver_changes)
    drive = engine_drive(n_steps, s.dt, cfg)
    return dict(
        params=random_designs(n_designs, spread, seed, cfg),
        drive_table=np.ascontiguousarray(drive.kernel_table(), dtype=np.float64),
        dt=float(s.dt),
        tol=float(s.tol),
        atol=float(s.atol),
        max_iter=int(s.max_iter),
        n_steps=int(n_steps),
    )


def _block(out):
    """Wait for JAX's asynchronous results (a no-op on NumPy arrays)."""
    for value in out.values():
        if hasattr(value, "block_until_ready"):
            value.block_until_ready()
    return out


def time_peer(name, params, drive_table, dt, tol, atol, max_iter, n_steps, repeats=3, **run_kwargs) -> dict:
    """Time peer ``name``: one call to compile and warm up, then ``repeats`` timed calls.

    compile_s = first call - run_s (JIT compilation; ~0 for NumPy); run_s = median of the
    timed calls [s]; system_steps_per_s = N n_steps / run_s; iterations_per_step =
    force evaluations / (N n_steps). JAX results stay on the device and are synchronised
    with block_until_ready (no host copy inside the timing)."""
    mod = peer(name)
    if name == "jax":
        run_kwargs.setdefault("to_numpy", False)
    args = (params, drive_table, dt, tol, atol, max_iter, n_steps)

    def call():
        t0 = time.perf_counter()
        out = _block(mod.run(*args, **run_kwargs))
        return time.perf_counter() - t0, out

    first, out = call()
    times = []
    for _ in range(repeats):
        t, out = call()
        times.append(t)
    run_s = statistics.median(times)
    n = len(params)
    return dict(
        compile_s=max(first - run_s, 0.0),
        run_s=run_s,
        system_steps_per_s=n * n_steps / run_s,
        iterations_per_step=float(out["evals"]) / (n * n_steps),
    )


def time_pistonnes(
    params, n_steps, solver: Solver | None = None, repeats=3, device="cpu", cfg: Config | None = None
) -> dict:
    """pistonnes' own throughput on the same case: integrate(batch, solver, ONE_PENDULUM,
    device) on the default drive truncated to n_steps (solver: Config()'s by default).
    run_s is the median kernel time pistonnes reports (launch to synchronise),
    system_steps_per_s = stats[:, S_STEPS].sum() / run_s."""
    from pistonnes.solver.runner import Batch, integrate

    cfg = cfg or Config()
    solver = solver or cfg.solver
    drive = engine_drive(n_steps, solver.dt, cfg)
    batch = Batch(np.asarray(params, dtype=np.float64), np.zeros(len(params), dtype=np.int64), (drive,))
    t0 = time.perf_counter()
    first = integrate(batch, solver, ONE_PENDULUM, device)
    first_s = time.perf_counter() - t0
    results = [integrate(batch, solver, ONE_PENDULUM, device) for _ in range(repeats)]
    run_s = statistics.median(r.run_s for r in results)
    stats = results[-1].stats
    steps = stats[:, S_STEPS].sum()
    return dict(
        compile_s=max(first.compile_s, first_s - run_s),
        run_s=run_s,
        system_steps_per_s=steps / run_s,
        iterations_per_step=stats[:, S_EVALS].sum() / steps,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--designs", type=int, default=4096)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: numba's)")
    ap.add_argument("--jax-backend", default=None, help="cpu, gpu or None (JAX's default backend)")
    ap.add_argument("--pistonnes-device", default="cpu")
    ap.add_argument("--peers", nargs="+", default=[*PEERS, "pistonnes"])
    args = ap.parse_args(argv)
    kw = inputs(args.designs, args.steps)
    print(
        f"N = {args.designs} designs, {args.steps} steps, dt {kw['dt']:g} s, tol {kw['tol']:g}, atol {kw['atol']:g}, max_iter {kw['max_iter']}, {os.cpu_count()} CPUs"
    )
    print("| implementation | compile [s] | run [s] | system-steps/s | iterations/step |")
    print("|---|---|---|---|---|")
    for name in args.peers:
        if name == "pistonnes":
            r = time_pistonnes(kw["params"], args.steps, repeats=args.repeats, device=args.pistonnes_device)
            label = f"pistonnes (Warp, {args.pistonnes_device})"
        else:
            extra = {}
            if name == "numba" and args.threads:
                extra["threads"] = args.threads
            if name == "jax" and args.jax_backend:
                extra["backend"] = args.jax_backend
            r = time_peer(name, **kw, repeats=args.repeats, **extra)
            label = name + (f" ({args.threads} threads)" if name == "numba" and args.threads else "")
            if name == "jax":
                import jax

                label += f" ({args.jax_backend or jax.default_backend()})"
        print(
            f"| {label} | {r['compile_s']:.2f} | {r['run_s']:.3f} | {r['system_steps_per_s']:.4g} | {r['iterations_per_step']:.3f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()


def cramer_solve3(m11, m12, m13, m21, m22, m23, m31, m32, m33, f1, f2, f3):
    """x of M x = f for a 3x3 M by Cramer's rule, in plain arithmetic: it runs on floats,
    numpy arrays and JAX tracers alike, and numba compiles it (numba_peer)."""
    c1 = m22 * m33 - m23 * m32
    c2 = m21 * m33 - m23 * m31
    c3 = m21 * m32 - m22 * m31
    det = m11 * c1 - m12 * c2 + m13 * c3
    x1 = (f1 * c1 - m12 * (f2 * m33 - m23 * f3) + m13 * (f2 * m32 - m22 * f3)) / det
    x2 = (m11 * (f2 * m33 - m23 * f3) - f1 * c2 + m13 * (m21 * f3 - f2 * m31)) / det
    x3 = (m11 * (m22 * f3 - f2 * m32) - m12 * (m21 * f3 - f2 * m31) + f1 * c3) / det
    return x1, x2, x3
