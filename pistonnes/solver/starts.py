"""Replicates: every design and every baseline integrated from k independent starts.

A lightly damped pendulum absorber may lock into a periodic orbit (NES capture,
kernels/lock.py) or not, and which one depends on where it starts; the piston's slap is
chaotic, so one trajectory's time average is one draw among many. ``[solver] replicates
= k >= 2`` runs each design k times in the same lockstep batch (a replicate is a row of
the batch, rows ``i k + r``), from k starts drawn once from ``[solver] start_seed``:

- the piston's top and bottom eccentricities uniform in (-c, c) (the row's clearance c
  [m]), at rest;
- the pendulums' angle uniform in [-start_angle, start_angle] [rad], at rest (every
  pendulum of a model with several at the same angle), unless a scenario's ``gamma0``
  sets it.

Replicate r of every design and of its 2-DOF baseline share start r (common random
numbers: the baseline takes the same eccentricities), so a design's improvement can be
paired by replicate (pistonnes.analysis.estimates.replicate_improvements). A *fresh* set of
replicates (``Grid.replicate`` = f >= 1: the re-evaluation of a pick on other starts)
draws its k starts from the stream (start_seed, f) instead of (start_seed, 0). With
k = 1 a design runs from MODEL.md's start, as before (the fresh set f then starts the
top eccentricity f nm off centre: pistonnes.config.scenarios).
"""

from __future__ import annotations

import numpy as np

from pistonnes.config.scenarios import INITIAL_ANGLE, REPLICATE_OFFSET

STARTS_KEY = 0x57A7  # keeps the starts' stream apart from the scenarios' and the design sampler's
START_COLUMNS = ("start_e_t", "start_e_b", "start_gamma")  # the replicates table's columns of a start [m, m, rad]


def start_draws(k: int, seed: int, fresh: int) -> np.ndarray:
    """[k, 3] uniforms in [-1, 1): the top and bottom eccentricities as fractions of the
    clearance and the pendulum angle as a fraction of start_angle, of starts 0..k-1 of
    the fresh set ``fresh``; the same on any host and for any chunking."""
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), STARTS_KEY, int(fresh)])))
    return 2.0 * rng.random((k, 3)) - 1.0


def replicate_initial(
    params_clearance: np.ndarray, base: np.ndarray | None, k: int, seed: int, fresh: int, angle: float, angle_set: bool
) -> np.ndarray:
    """Initial rows [n k, 6] (e_t, e_b, gamma [m, m, rad], their rates) of n rows, each
    repeated k times (row i k + r is start r of row i): ``params_clearance`` [n] the
    rows' clearances [m], ``base`` [n, 6] the rows' own initial states or None, ``angle``
    the start_angle [rad]; where ``angle_set`` (a scenario's gamma0) the rows keep
    their own angle."""
    n = len(params_clearance)
    draws = start_draws(k, seed, fresh)
    out = np.zeros((n * k, 6)) if base is None else np.repeat(np.asarray(base, dtype=np.float64), k, axis=0)
    c = np.repeat(np.asarray(params_clearance, dtype=np.float64), k)
    out[:, 0] = np.tile(draws[:, 0], n) * c
    out[:, 1] = np.tile(draws[:, 1], n) * c
    if not angle_set:
        out[:, 2] = np.tile(draws[:, 2], n) * angle
    out[:, 3:] = 0.0
    return out


def chunk_initial(grid, chunk) -> np.ndarray:
    """Initial rows [n k, 6] of a chunk's n rows (designs or operating points) for the
    grid's ``[solver] replicates`` k >= 2: what build_batch integrates and the
    replicates table records."""
    s = grid.base.solver
    n = len(chunk.ids)
    clearance = chunk.values.get("piston.clearance")
    clearance = np.full(n, grid.base.piston.clearance) if clearance is None else np.asarray(clearance, dtype=float)
    angle_set = INITIAL_ANGLE in chunk.values
    return replicate_initial(
        clearance, chunk.initial, s.replicates, s.start_seed, grid.replicate, s.start_angle, angle_set
    )


def initial_states(n: int, gamma0: np.ndarray | None, replicate: int) -> np.ndarray | None:
    """Batch.initial rows [n, 6] for scenarios' initial angles and a replicate (None
    where both are MODEL.md's start)."""
    if gamma0 is None and replicate == 0:
        return None
    initial = np.zeros((n, 6))
    if gamma0 is not None:
        initial[:, 2] = gamma0
    initial[:, 0] = REPLICATE_OFFSET * replicate
    return initial


def initial_for(model, initial: np.ndarray | None) -> np.ndarray | None:
    """initial_states' rows [n, 6] (e_t, e_b, gamma, and their rates) for ``model``
    (a layout.Model): as they are for the baseline and one pendulum, else with every
    pendulum started at the first's angle and rate (gamma0 and the replicate's offset
    are the same for all)."""
    if initial is None or model.dofs == 3:
        return initial
    n = model.slots
    q = np.column_stack([initial[:, 0], initial[:, 1], *([initial[:, 2]] * n)])
    v = np.column_stack([initial[:, 3], initial[:, 4], *([initial[:, 5]] * n)])
    return np.hstack([q, v])
