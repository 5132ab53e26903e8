"""The corrector of the time loop: the predictor that starts each step, and the
fixed-point iteration's test, with its bracket and bisection for stalled steps
(MODEL.md §5; docs/model.md, "Stalled steps"; docs/convergence.md, "Predictor order").

The predictor extrapolates the polynomial of degree ``order`` through the last
order + 1 accelerations one step on (predictor_weights). The iteration a^(k+1) =
M^-1 f(a^(k)) stops once every component changes by less than tol |a| + atol; a step
still unconverged after BRACKET_AFTER iterations (a contact onset, where the Hertz
damping's slope is unbounded) brackets each component's fixed point by the residual's
sign and bisects, and is accepted once its bracket is narrower than the tolerance.
"""

import math
from types import SimpleNamespace

import warp as wp

from pistonnes.kernels.cache import built_once

BRACKET_AFTER = 8  # corrector iterations before a stalled step is bracketed and bisected
MAX_PREDICTOR = 5  # highest order of the predictor's extrapolation ([solver] predictor)


def predictor_weights(order: int) -> tuple:
    """Weights w_0..w_order of the predictor a_(n+1) ~ sum_j w_j a_(n-j): the polynomial
    of degree ``order`` through the last order + 1 accelerations, at the next step,
    w_j = (-1)^j C(order + 1, j + 1) (order 2: 3, -3, 1). They sum to 1."""
    if not 1 <= order <= MAX_PREDICTOR:
        raise ValueError(f"predictor = {order!r}: expected an order from 1 to {MAX_PREDICTOR}")
    return tuple(float((-1) ** j * math.comb(order + 1, j + 1)) for j in range(order + 1))


@built_once
def history_type(real, rows: int, dofs: int = 3):
    """The previous accelerations a_(n-1), ..., a_(n-rows) of a state of ``dofs``
    components as the rows of a matrix."""
    return wp.types.matrix(shape=(rows, dofs), dtype=real)


@built_once
def build(real, order: int, dofs: int = 3):
    """The corrector's functions for states of ``dofs`` components in ``real`` and a
    predictor of ``order``."""
    state = wp.types.vector(dofs, real)
    weights = predictor_weights(order)
    History = history_type(real, order, dofs)

    @wp.func
    def bisect(guess: real, new: real, lo: real, hi: real):
        """One bracketing step on a component whose iteration stalls: the residual's
        sign says on which side of the guess the fixed point lies. Returns (next guess,
        lo, hi); halves the step while the bracket is still open."""
        if new > guess:
            lo = wp.max(lo, guess)
        else:
            hi = wp.min(hi, guess)
        nxt = guess + real(0.5) * (new - guess)
        if lo > real(-1.0e29) and hi < real(1.0e29):
            nxt = real(0.5) * (lo + hi)
        return nxt, lo, hi

    @wp.func
    def extrapolate(a: state, previous: History):
        """The predictor of a_(n+1) from a = a_n and the previous accelerations."""
        guess = real(wp.static(weights[0])) * a
        for j in range(wp.static(order)):
            guess = guess + real(wp.static(weights[j + 1])) * previous[j]
        return guess

    @wp.func
    def shifted(a: state, previous: History):
        """The previous accelerations one step on: a = a_n becomes the first row."""
        out = History()
        out[0] = a
        for j in range(wp.static(order - 1)):
            out[j + 1] = previous[j]
        return out

    @wp.func(inline=True)
    def correct(
        guess: state, new: state, iterations: int, i: int, bracket: wp.array2d(dtype=state), tol: real, atol: real
    ):
        """One corrector iteration of design i: ``new`` = M^-1 f evaluated at the iterate
        ``guess`` [m/s^2, m/s^2, then rad/s^2], ``iterations`` evaluations of this step
        so far. Returns (next iterate, 1 if the step has converged else 0)."""
        huge = real(1.0e30)  # open bracket; fits float32 too
        change = new - guess
        converged = 0
        within = wp.abs(change[0]) <= tol * wp.abs(new[0]) + atol
        for j in range(1, wp.static(dofs)):
            within = within and wp.abs(change[j]) <= tol * wp.abs(new[j]) + atol
        if within:
            converged = 1
            guess = new
        elif iterations >= BRACKET_AFTER:
            # at a contact onset c_H ~ delta^(1/4) has an unbounded slope and the
            # iterates can flip between touching and free forever; the map is
            # monotone there, so bracket each component's fixed point and bisect.
            # The bracket lives in memory: it is rare, and registers are not.
            lo = state(-huge)
            hi = state(huge)
            if iterations > BRACKET_AFTER:
                lo = bracket[i, 0]
                hi = bracket[i, 1]
            g = state()
            lo1 = state()
            hi1 = state()
            for j in range(wp.static(dofs)):
                gj, loj, hij = bisect(guess[j], new[j], lo[j], hi[j])
                g[j] = gj
                lo1[j] = loj
                hi1[j] = hij
            guess = g
            bracket[i, 0] = lo1
            bracket[i, 1] = hi1
            # a component whose bracket is narrower than the tolerance has its fixed
            # point located as closely as the test above asks; where the rounded map
            # jumps across such a bracket (float32 at a contact onset) no iterate can
            # pass that test, so the step is accepted at the bracket's midpoint
            located = hi1[0] - lo1[0] <= tol * wp.abs(g[0]) + atol or wp.abs(change[0]) <= tol * wp.abs(new[0]) + atol
            for j in range(1, wp.static(dofs)):
                located = located and (
                    hi1[j] - lo1[j] <= tol * wp.abs(g[j]) + atol or wp.abs(change[j]) <= tol * wp.abs(new[j]) + atol
                )
            if located:
                converged = 1
        else:
            guess = new
        return guess, converged

    return SimpleNamespace(History=History, bisect=bisect, extrapolate=extrapolate, shifted=shifted, correct=correct)
