"""Check a peer against pistonnes: same designs, same drive, same corrector.

    python -m benchmarks.peers.check [--designs 8] [--steps 4000] [numpy numba jax]

check_peer integrates random designs (k_t, c_t, mass_ratio, L_t and clearance varied by
up to +-10 % around Config()'s defaults) on the default operating point's drive at
dt = 5 us with pistonnes (Warp, CPU, history at every step) and with the peer, both
with the corrector at tol = 1e-8, and compares the trajectories e_t, e_b and gamma over
n_steps. The deviation is measured in clearances: |d e_t| / c, |d e_b| / c and, for the
pendulum, the lateral displacement of its mass L_t |d gamma| / c. It also compares the
one-cycle metrics (pistonnes closes one cycle over the truncated drive) and the force
evaluations.

What the check found (seeds 1-3, 8 designs): the response amplifies rounding. Between
steps ~1500 and ~3000 a last-bit difference grows about tenfold per 100 steps, so any
float64 implementation whose rounding differs from pistonnes' (another 3x3 solve, FMA
contraction as XLA does on CPU) stays far below 1e-6 clearances up to ~2300 steps
(~1e-10 at 1500) and reaches 1e-4..5e-4 by 3000-4000 steps. pistonnes against itself
with every parameter nudged by one ulp (:func:`rounding_floor`) deviates just as much.
With pistonnes' operation order (``eom="pistonnes"``, kernels/eom.py as of commit
fb15fd1) the NumPy and Numba peers reproduce that pistonnes bit for bit over 4000 steps,
metrics and force evaluations included, and over a 104,000-step run at 3000 rpm whose
step 10,000 takes the bracketing branch (JAX too on CPU when XLA may not fuse
multiply-adds, XLA_FLAGS=--xla_cpu_max_isa=AVX): the algorithm is the same; only
rounding differs. Once pistonnes' arithmetic changes, that variant is merely close.
So the 1e-6 bound is a test of faithfulness up to ~2000 steps, and beyond that the
deviation is to be compared with the rounding floor.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from pistonnes.config import Config
from pistonnes.model.layout import MEAN, ONE_PENDULUM, S_BORE_MIN, S_EVALS, S_MAXITER_STEPS, H, P, stat_column
from pistonnes.model.layout import METRIC_NAMES as PISTONNES_METRICS
from pistonnes.solver.runner import Batch, integrate

from .common import METRIC_NAMES, engine_drive, peer, random_designs

CHECK_TOL = 1e-8  # corrector tolerance of the check
BOUND = 1e-6  # [clearances] a faithful peer stays within this of pistonnes


def pistonnes_reference(params: np.ndarray, n_steps: int, dt: float = 5e-6, tol: float = CHECK_TOL):
    """pistonnes' BatchResult on the default drive truncated to n_steps (one cycle,
    no warm-up, history at every step), and the drive."""
    cfg = Config()
    solver = dataclasses.replace(cfg.solver, dt=dt, tol=tol, warmup_cycles=0, eval_cycles=1)
    drive = engine_drive(n_steps, dt, cfg)
    batch = Batch(params, np.zeros(len(params), dtype=np.int64), (drive,))
    return integrate(batch, solver, ONE_PENDULUM, "cpu", record_stride=1), drive, solver


def compare(params, ref, out, n_steps) -> dict:
    """Deviations of a peer's run ``out`` from pistonnes' ``ref``."""
    hist = ref.history[:, : n_steps + 1]
    mine = np.asarray(out["traj"])[:, : n_steps + 1]
    c = params[:, P["clearance"]][:, None]
    L_t = params[:, P["L_t"]][:, None]
    dev = np.stack(
        [
            np.abs(mine[..., 0] - hist[..., H["e_t"]]) / c,
            np.abs(mine[..., 1] - hist[..., H["e_b"]]) / c,
            L_t * np.abs(mine[..., 2] - hist[..., H["gamma"]]) / c,
        ]
    )
    # pistonnes' stats: mean of each metric over its one cycle, then bore_min
    means = [stat_column(name, MEAN) for name in PISTONNES_METRICS]
    theirs = np.concatenate([ref.stats[:, means], ref.stats[:, [S_BORE_MIN]]], axis=1)
    ours = np.asarray(out["metrics"])
    scale = np.maximum(np.abs(theirs), 1e-300)
    metric_dev = {
        name: float(np.max(np.abs(ours[:, j] - theirs[:, j]) / scale[:, j])) for j, name in enumerate(METRIC_NAMES)
    }
    by_step = np.max(dev, axis=(0, 1))
    over = np.flatnonzero(~(by_step < BOUND))
    return dict(
        trajectory=float(np.nanmax(dev)),
        by_step=by_step,
        first_over_bound=int(over[0]) if len(over) else None,
        e_t=float(np.nanmax(dev[0])),
        e_b=float(np.nanmax(dev[1])),
        gamma=float(np.nanmax(dev[2])),
        finite=bool(np.isfinite(mine).all()),
        metrics_rel=metric_dev,
        evals=(int(out["evals"]), int(ref.stats[:, S_EVALS].sum())),
        maxiter_steps=(int(np.sum(out["maxiter_steps"])), int(ref.stats[:, S_MAXITER_STEPS].sum())),
        peak_e_over_c=float(np.max(np.abs(hist[..., [H["e_t"], H["e_b"]]]) / c[..., None])),
        peak_gamma=float(np.max(np.abs(hist[..., H["gamma"]]))),
    )


def check_peer(name: str, n_designs: int = 8, n_steps: int = 4000, seed: int = 1, details: bool = False, **run_kwargs):
    """Max deviation [clearances] of peer ``name``'s e_t, e_b, gamma (as L_t gamma)
    from pistonnes' over n_steps; with details=True, also the full comparison dict."""
    params = random_designs(n_designs, 0.1, seed)
    ref, drive, solver = pistonnes_reference(params, n_steps)
    out = peer(name).run(
        params,
        drive.kernel_table(),
        solver.dt,
        solver.tol,
        solver.atol,
        solver.max_iter,
        n_steps,
        record=True,
        **run_kwargs,
    )
    result = compare(params, ref, out, n_steps)
    return (result["trajectory"], result) if details else result["trajectory"]


def rounding_floor(n_designs: int = 8, n_steps: int = 4000, seed: int = 1) -> float:
    """The deviation [clearances, as check_peer measures it] of pistonnes from itself
    when every parameter of every design is nudged by one ulp: what rounding alone
    does to the trajectories over n_steps."""
    params = random_designs(n_designs, 0.1, seed)
    ref, _, _ = pistonnes_reference(params, n_steps)
    nudged, _, _ = pistonnes_reference(np.nextafter(params, np.inf), n_steps)
    traj = nudged.history[..., [H["e_t"], H["e_b"], H["gamma"]]]
    return compare(
        params,
        ref,
        dict(traj=traj, metrics=np.zeros((n_designs, len(METRIC_NAMES))), evals=0, maxiter_steps=0),
        n_steps,
    )["trajectory"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("peers", nargs="*", default=["numpy", "numba", "jax"])
    ap.add_argument("--designs", type=int, default=8)
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    floor = rounding_floor(args.designs, args.steps, args.seed)
    print(
        f"rounding floor (pistonnes vs pistonnes with parameters nudged by 1 ulp) over {args.steps} steps: {floor:.3e} clearances"
    )
    for name in args.peers:
        dev, r = check_peer(name, args.designs, args.steps, args.seed, details=True)
        same = check_peer(name, args.designs, args.steps, args.seed, eom="pistonnes")
        worst = max(r["metrics_rel"], key=r["metrics_rel"].get)
        verdict = "PASS" if dev < BOUND else ("at the rounding floor" if dev <= 10 * floor else "FAIL")
        print(
            f"{name}: max deviation {dev:.3e} clearances (e_t {r['e_t']:.2e}, e_b {r['e_b']:.2e}, L_t gamma {r['gamma']:.2e}) "
            f"{verdict}, above {BOUND:g} from step {r['first_over_bound']} | with eom='pistonnes': {same:.3e} | "
            f"metrics: worst rel. {worst} {r['metrics_rel'][worst]:.2e} | "
            f"evals peer/pistonnes {r['evals'][0]}/{r['evals'][1]} | max-iter steps {r['maxiter_steps'][0]}/{r['maxiter_steps'][1]} | "
            f"peak |e|/c {r['peak_e_over_c']:.2f}, peak |gamma| {r['peak_gamma']:.3g} rad",
            flush=True,
        )


if __name__ == "__main__":
    main()
