"""The least warm-up of each design: a number of its pendulums' decay times.

A lightly damped pendulum may lock into a periodic orbit (NES capture, kernels/lock.py)
long after its first cycles look stationary: at c_t = 0.0015-0.0025 N m s/rad a start
locks anywhere from cycle 3 to 170, and the default stationarity check (which cannot see
a lock that has not happened yet) accepted windows 20-40 cycles in, when 20-33 % of starts
had locked, against 53-58 % by cycle 140 (docs/convergence.md, "Replicates"). The
pendulum's free decay time tau = 2 I_t / c_t [s], I_t = m_t L_t^2 [kg m^2], grows as the
damping falls, and so does the time its capture takes (about 5-90 tau in the long runs);
``[solver] warmup_decay_times`` = N asks every design's check window to start no earlier
than N tau, in engine cycles of its operating point, and no later than
max_warmup_cycles - eval_cycles (so that a check and a window still fit the run). An
undamped pendulum (c_t = 0) has no decay and cannot settle into an attracting orbit: it
takes no such minimum, nor does the 2-DOF piston.
"""

from __future__ import annotations

import numpy as np

from pistonnes.kernels.series import checks_stationarity
from pistonnes.model.layout import Model


def least_warmup(
    params: np.ndarray, cycle_s: np.ndarray, model: Model, solver, max_cycles: int | None = None
) -> np.ndarray:
    """[n] int32: the cycle before which no design's check window may start, from its
    parameter rows ``params`` [n, len(model.params)] (SI) and its engine cycle's duration
    ``cycle_s`` [n] [s]; ``solver`` gives warmup_decay_times, warmup_cycles and
    eval_cycles, and ``max_cycles`` the run's cycles (default solver.max_cycles). A run
    too short to check stationarity (a fixed warm-up) keeps warmup_cycles."""
    n = len(params)
    least = np.full(n, int(solver.warmup_cycles), dtype=np.int64)
    max_cycles = solver.max_cycles if max_cycles is None else int(max_cycles)
    checked = checks_stationarity(solver.warmup_cycles, solver.eval_cycles, max_cycles)
    if model.absorbers == 0 or solver.warmup_decay_times <= 0 or not checked:
        return least.astype(np.int32)
    P = model.P
    carried = params[:, P["m_pis"]] + params[:, P["m_pin"]]
    tau = np.zeros(n)
    for j in range(1, model.slots + 1):
        own = model.absorber_params(j)
        c_t, mu, L_t = (params[:, own[name]] for name in ("c_t", "mass_ratio", "L_t"))
        inertia = mu * carried * L_t**2
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = np.fmax(tau, np.where(c_t > 0, 2.0 * inertia / c_t, 0.0))
    cap = max(int(solver.warmup_cycles), max_cycles - 2 * int(solver.eval_cycles))
    cycles = np.ceil(solver.warmup_decay_times * tau / np.asarray(cycle_s, dtype=np.float64))
    cycles = np.where(np.isfinite(cycles), cycles, cap)
    return np.clip(np.maximum(least, cycles), 0, cap).astype(np.int32)


def cycle_seconds(drives, op_index: np.ndarray) -> np.ndarray:
    """[n] the duration [s] of one engine cycle at each design's operating point."""
    per_op = np.array([(d.cycle_start[1] - d.cycle_start[0]) * d.dt for d in drives])
    return per_op[np.asarray(op_index, dtype=np.int64)]
