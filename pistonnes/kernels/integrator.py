"""The time loop: one thread per design, Newmark average acceleration with a
fixed-point corrector, metrics accumulated as it goes (MODEL.md §5-6).

Newmark (beta_N = 1/4, gamma_N = 1/2) at a fixed step h:
    q_{n+1} = q_n + h v_n + h^2/4 (a_n + a_{n+1}),  v_{n+1} = v_n + h/2 (a_n + a_{n+1}).
The corrector iterates a^(k+1) = M^-1 f(q_{n+1}(a^(k)), v_{n+1}(a^(k)), t_{n+1}) from the
predictor a^(0) = 2 a_n - a_{n-1} (linear extrapolation of the acceleration) until every
component changes by less than tol |a| + atol. Against the constant predictor a_n this
cuts the iterations at tol 1e-3 from about 2.5 to 1.8 a step (docs/convergence.md). The
accepted step keeps the state built from the last iterate and the acceleration
evaluated there, so that state, loads and acceleration of a step are consistent.

A design stops early, flagged diverged, when a state is non-finite or an eccentricity
exceeds DIVERGENCE_FACTOR clearances.
"""

import functools

import warp as wp

from ..layout import (
    DIVERGENCE_FACTOR,
    FLAG_DIVERGED,
    H,
    S_BRACKETED,
    S_EVALS,
    S_MAXITER_STEPS,
    S_STEPS,
)
from . import eom, metrics

f64 = wp.float64
BRACKET_AFTER = 8  # corrector iterations before a stalled step is bracketed and bisected


@functools.cache
def integrator_kernel(real, with_absorber: bool, record: bool, max_registers: int | None = None):
    """The batch kernel for one precision, model (2-DOF or 3-DOF) and history option;
    on CUDA, ``max_registers`` caps the registers per thread (None: the compiler's choice).

    Inputs: params [n, len(PARAMS)] (real), op_of [n] (int32: row of the drive tables),
    initial [n, 6] (real: q then q_dot at t = 0, zero for MODEL.md's start), drive [n_ops, n_steps_max + 1] of (ydd + g, tan_phi, F_G), cycle_start [n_ops, K + 1]
    (int32), n_warmup, n_cycles = K, dt [s], tol, atol, max_iter.
    Outputs: stats [n, N_STATS] (float64, pre-filled by the host), flags [n] (int32),
    history [n, n_records, N_HISTORY] (float64; written only when ``record``) every
    ``stride`` steps.
    """
    E = eom.build(real)
    M = metrics.build(real)
    vec3 = E.vec3
    absorber = 1 if with_absorber else 0
    accelerations = E.accelerations_3dof if with_absorber else E.accelerations_2dof

    @wp.func
    def write_history(history: wp.array3d(dtype=f64), i: int, rec: int, q: vec3, v: vec3, acc: vec3, W_t: real, W_b: real, iterations: int):
        for j in range(3):
            history[i, rec, wp.static(H["e_t"]) + j] = f64(q[j])
            history[i, rec, wp.static(H["e_t_d"]) + j] = f64(v[j])
            history[i, rec, wp.static(H["e_t_dd"]) + j] = f64(acc[j])
        zero = f64(0.0)
        history[i, rec, wp.static(H["W_tT"])] = wp.where(q[0] > real(0.0), f64(W_t), zero)
        history[i, rec, wp.static(H["W_tA"])] = wp.where(q[0] > real(0.0), zero, f64(W_t))
        history[i, rec, wp.static(H["W_bT"])] = wp.where(q[1] > real(0.0), f64(W_b), zero)
        history[i, rec, wp.static(H["W_bA"])] = wp.where(q[1] > real(0.0), zero, f64(W_b))
        history[i, rec, wp.static(H["iterations"])] = f64(iterations)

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

    options = {} if max_registers is None else {"cuda_max_registers": int(max_registers)}

    @wp.kernel(module="unique", enable_backward=False, **options)
    def integrate(
        params: wp.array2d(dtype=real),
        op_of: wp.array(dtype=wp.int32),
        initial: wp.array2d(dtype=real),
        drive: wp.array2d(dtype=vec3),
        cycle_start: wp.array2d(dtype=wp.int32),
        n_warmup: int,
        n_cycles: int,
        dt: real,
        tol: real,
        atol: real,
        max_iter: int,
        stats: wp.array2d(dtype=f64),
        flags: wp.array(dtype=wp.int32),
        history: wp.array3d(dtype=f64),
        stride: int,
    ):
        i = wp.tid()
        d = E.load_design(params, i, absorber)
        op = int(op_of[i])
        bound = real(DIVERGENCE_FACTOR) * d.clearance
        half = real(0.5)
        h = dt
        h_half = half * h
        h2_quarter = real(0.25) * h * h
        huge = real(1.0e30)  # open bracket; fits float32 too

        # MODEL.md §5 starts centred, along the axis, at rest (initial = 0 from the host)
        q = vec3(initial[i, 0], initial[i, 1], initial[i, 2])
        v = vec3(initial[i, 3], initial[i, 4], initial[i, 5])
        acc, W_t, W_b, sin_g = accelerations(q, v, drive[op, 0], d)

        acc_prev = acc
        cycle = M.new_cycle()
        walls = M.new_walls()
        k = int(0)
        boundary = int(cycle_start[op, 1])
        n_end = int(cycle_start[op, n_cycles])
        evals = int(0)
        maxiter_steps = int(0)
        bracketed = int(0)
        iterations = int(0)
        n = int(0)
        cycle, walls = M.accumulate(
            cycle, walls, params, i, q[0], q[1], q[2], v[0], v[1], acc[0], acc[1],
            W_t, W_b, sin_g, d.clearance, d.inv_L, d.a, d.L_t, d.C_p, dt, absorber,
        )
        if wp.static(record):
            write_history(history, i, 0, q, v, acc, W_t, W_b, 0)

        # One force evaluation per pass of this loop. A lane whose step has converged
        # starts its next step on the next pass, so the lanes of a warp (designs that
        # need different numbers of corrector iterations) never wait for one another:
        # the warp pays the mean iteration count, not the maximum.
        drive_next = drive[op, 1]
        guess = acc + (acc - acc_prev)  # predictor: linear extrapolation
        lo = vec3(-huge, -huge, -huge)
        hi = vec3(huge, huge, huge)
        while n < n_end:
            q1 = q + h * v + h2_quarter * (acc + guess)
            v1 = v + h_half * (acc + guess)
            new, W_t, W_b, sin_g = accelerations(q1, v1, drive_next, d)
            iterations += 1
            change = new - guess
            converged = int(0)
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
                # monotone there, so bracket each component's fixed point and bisect
                g0, lo0, hi0 = bisect(guess[0], new[0], lo[0], hi[0])
                g1, lo1, hi1 = bisect(guess[1], new[1], lo[1], hi[1])
                g2, lo2, hi2 = bisect(guess[2], new[2], lo[2], hi[2])
                guess = vec3(g0, g1, g2)
                lo = vec3(lo0, lo1, lo2)
                hi = vec3(hi0, hi1, hi2)
            else:
                guess = new
            if converged == 0 and iterations < max_iter:
                continue

            # the step is accepted
            q = q1
            v = v1
            acc_prev = acc
            acc = guess
            n += 1
            evals += iterations
            if converged == 0:
                maxiter_steps += 1
            if iterations > BRACKET_AFTER:
                bracketed += 1

            # a NaN fails every comparison, and one non-finite term makes the sum so
            healthy = wp.abs(q[0]) < bound and wp.abs(q[1]) < bound and wp.isfinite(q[2] + v[0] + v[1] + v[2] + acc[0] + acc[1] + acc[2])
            if not healthy:
                flags[i] = wp.int32(FLAG_DIVERGED)
                break

            if wp.static(record):
                if n % stride == 0:
                    write_history(history, i, n // stride, q, v, acc, W_t, W_b, iterations)

            if n == boundary:
                if k >= n_warmup:
                    M.close_cycle(stats, params, i, cycle)
                cycle = M.new_cycle()
                k += 1
                if k >= n_cycles:
                    break
                boundary = int(cycle_start[op, k + 1])

            cycle, walls = M.accumulate(
                cycle, walls, params, i, q[0], q[1], q[2], v[0], v[1], acc[0], acc[1],
                W_t, W_b, sin_g, d.clearance, d.inv_L, d.a, d.L_t, d.C_p, dt, absorber,
            )

            # the next step's predictor
            iterations = int(0)
            guess = acc + (acc - acc_prev)
            lo = vec3(-huge, -huge, -huge)
            hi = vec3(huge, huge, huge)
            drive_next = drive[op, n + 1]

        stats[i, wp.static(S_EVALS)] = f64(evals)
        stats[i, wp.static(S_MAXITER_STEPS)] = f64(maxiter_steps)
        stats[i, wp.static(S_STEPS)] = f64(n)
        stats[i, wp.static(S_BRACKETED)] = f64(bracketed)

    return integrate
