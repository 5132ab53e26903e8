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

from .cache import built_once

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
def history_type(real, rows: int):
    """The previous accelerations a_(n-1), ..., a_(n-rows) as the rows of a matrix."""
    return wp.types.matrix(shape=(rows, 3), dtype=real)


@built_once
def build(real, order: int):
    """The corrector's functions for states in ``real`` and a predictor of ``order``."""
    vec3 = wp.types.vector(3, real)
    weights = predictor_weights(order)
    History = history_type(real, order)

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
    def extrapolate(a: vec3, previous: History):
        """The predictor of a_(n+1) from a = a_n and the previous accelerations."""
        guess = real(wp.static(weights[0])) * a
        for j in range(wp.static(order)):
            guess = guess + real(wp.static(weights[j + 1])) * previous[j]
        return guess

    @wp.func
    def shifted(a: vec3, previous: History):
        """The previous accelerations one step on: a = a_n becomes the first row."""
        out = History()
        out[0] = a
        for j in range(wp.static(order - 1)):
            out[j + 1] = previous[j]
        return out

    @wp.func(inline=True)
    def correct(
        guess: vec3, new: vec3, iterations: int, i: int, bracket: wp.array2d(dtype=vec3), tol: real, atol: real
    ):
        """One corrector iteration of design i: ``new`` = M^-1 f evaluated at the iterate
        ``guess`` [m/s^2, m/s^2, rad/s^2], ``iterations`` evaluations of this step so far.
        Returns (next iterate, 1 if the step has converged else 0)."""
        huge = real(1.0e30)  # open bracket; fits float32 too
        change = new - guess
        converged = 0
        if (
            wp.abs(change[0]) <= tol * wp.abs(new[0]) + atol
            and wp.abs(change[1]) <= tol * wp.abs(new[1]) + atol
            and wp.abs(change[2]) <= tol * wp.abs(new[2]) + atol
        ):
            converged = 1
            guess = new
        elif iterations >= BRACKET_AFTER:
            # at a contact onset c_H ~ delta^(1/4) has an unbounded slope and the
            # iterates can flip between touching and free forever; the map is
            # monotone there, so bracket each component's fixed point and bisect.
            # The bracket lives in memory: it is rare, and registers are not.
            lo = vec3(-huge, -huge, -huge)
            hi = vec3(huge, huge, huge)
            if iterations > BRACKET_AFTER:
                lo = bracket[i, 0]
                hi = bracket[i, 1]
            g0, lo0, hi0 = bisect(guess[0], new[0], lo[0], hi[0])
            g1, lo1, hi1 = bisect(guess[1], new[1], lo[1], hi[1])
            g2, lo2, hi2 = bisect(guess[2], new[2], lo[2], hi[2])
            guess = vec3(g0, g1, g2)
            bracket[i, 0] = vec3(lo0, lo1, lo2)
            bracket[i, 1] = vec3(hi0, hi1, hi2)
            # a component whose bracket is narrower than the tolerance has its fixed
            # point located as closely as the test above asks; where the rounded map
            # jumps across such a bracket (float32 at a contact onset) no iterate can
            # pass that test, so the step is accepted at the bracket's midpoint
            if (
                (hi0 - lo0 <= tol * wp.abs(g0) + atol or wp.abs(change[0]) <= tol * wp.abs(new[0]) + atol)
                and (hi1 - lo1 <= tol * wp.abs(g1) + atol or wp.abs(change[1]) <= tol * wp.abs(new[1]) + atol)
                and (hi2 - lo2 <= tol * wp.abs(g2) + atol or wp.abs(change[2]) <= tol * wp.abs(new[2]) + atol)
            ):
                converged = 1
        else:
            guess = new
        return guess, converged

    return SimpleNamespace(History=History, bisect=bisect, extrapolate=extrapolate, shifted=shifted, correct=correct)
