"""NES capture: when a pendulum has locked into a periodic orbit synchronised with the
engine (docs/convergence.md, "Warm-up until stationary"; docs/model.md, "NES capture").

A lightly damped pendulum absorber has more than one long-run behaviour: it keeps
swinging irregularly with the piston's slap, or it locks into a periodic orbit whose
per-cycle peak angle then repeats to about 1e-4 to 2e-3 of itself, and the piston's
severity is lower (the NES's capture). Which one, and when, depends on the start.

Cycle j is *locked* when the peak angle |gamma| of every pendulum stayed above
LOCK_FLOOR and, for a period P of LOCK_PERIODS (an orbit of one engine cycle, or of two:
peaks alternating between two values, which about one lightly damped run in seven ends
in, lowering the severity as a one-cycle orbit does), each of the LOCK_RUN - 1 cycles up
to j repeated the cycle P before it within LOCK_TOLERANCE of itself. Measured on 36 designs (k_t 20-90 N m/rad^3,
c_t 0-0.045 N m s/rad, 3000 and 4200 rpm, 110 cycles from rest): locked orbits changed by
at most 2.3e-3 from cycle to cycle, unlocked ones by less than 5e-3 in 1-4 % of cycles,
so that two such cycles in a row (LOCK_RUN = 3) come by chance about once in a thousand.

This module holds the rule and its numpy form (per-cycle tables of ``pistonnes run``); the
kernel form is in kernels/series.py (window_stats). No Warp here.
"""

from __future__ import annotations

import numpy as np

LOCK_TOLERANCE = 5.0e-3  # largest relative change of a locked pendulum's peak angle from one cycle to the next
LOCK_RUN = 3  # LOCK_RUN - 1 consecutive cycles, the one judged the last, must each repeat the cycle a period before
LOCK_PERIODS = (1, 2)  # [engine cycles] the orbits recognised
LOCK_FLOOR = 1.0e-2  # [rad] a smaller peak angle is a forced response, never a lock (and a 2-DOF piston's 0)


def locked_cycles(peaks: np.ndarray) -> np.ndarray:
    """Per cycle, whether it is locked: ``peaks`` [cycles, pendulums] (or [cycles]) of
    peak |gamma| [rad]; returns bool [cycles] (False where the run is too short to tell)."""
    g = np.asarray(peaks, dtype=np.float64)
    if g.ndim == 1:
        g = g[:, None]
    out = np.zeros(len(g), dtype=bool)
    for period in LOCK_PERIODS:
        if len(g) <= period:
            continue
        now, before = g[period:], g[:-period]
        repeat = np.abs(now - before) <= LOCK_TOLERANCE * np.maximum(now, before)
        step = np.all(repeat & (now > LOCK_FLOOR) & (before > LOCK_FLOOR), axis=1)  # cycle period + m repeats m
        for j in range(LOCK_RUN - 2 + period, len(g)):
            out[j] |= bool(np.all(step[j - period - (LOCK_RUN - 2) : j - period + 1]))
    return out
