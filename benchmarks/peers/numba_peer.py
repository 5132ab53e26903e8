"""Numba peer: one compiled function, ``numba.prange`` over designs, the time loop of
each design inside (``@njit(parallel=True, fastmath=False)``), scalars throughout.

MODEL.md §4-5 as a Numba user would write it: per design the mass matrix M(q) and
right-hand side f(q, q_dot) of the 3-DOF piston are formed entry by entry and the 3x3
system solved by Cramer's rule. Newmark average acceleration with pistonnes' fixed-point
corrector: predictor a0 = the quartic extrapolation 5 a_n - 10 a_{n-1} + 10 a_{n-2} - 5 a_{n-3} + a_{n-4} (common.PREDICTOR_WEIGHTS); iterate until every component changes by at
most tol |a| + atol or max_iter is reached; the accepted state is the one built from the
last iterate, the acceleration the one evaluated there; like pistonnes (since fb15fd1),
a design still unconverged after BRACKET_AFTER = 8 iterations brackets each component
by the residual's sign and bisects. Each design iterates on its
own (no lockstep). pistonnes' per-step metric work is done in registers, and a design
whose state becomes non-finite or leaves 100 clearances stops there, flagged, as in
pistonnes.

``eom="pistonnes"`` replaces Cramer's rule by pistonnes' own operation order (the
Schur elimination of kernels/eom.py as of commit fb15fd1): a diagnostic that showed
the algorithm to be the same bit for bit, since the response amplifies rounding
differences (benchmarks/peers/check.py).

Compiled functions are cached on disk (``cache=True``, in __pycache__).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

from pistonnes.model.layout import DIVERGENCE_FACTOR, P

from .common import BRACKET_AFTER, BRACKET_OPEN, N_METRICS, OPEN, PREDICTOR_WEIGHTS, cramer_solve3

# the predictor's weights on a_n, ..., a_(n-4), as the compiled loop's constants (the
# scalars below hold four previous accelerations)
W0, W1, W2, W3, W4 = PREDICTOR_WEIGHTS

_cramer = njit(cache=True, inline="always")(cramer_solve3)

EOMS = {"cramer": 0, "pistonnes": 1}

_m_pis, _m_pin, _I_pis, _a, _b, _L = P["m_pis"], P["m_pin"], P["I_pis"], P["a"], P["b"], P["L"]
_C_p, _C_g, _c, _k_H, _zeta_H = P["C_p"], P["C_g"], P["clearance"], P["k_H"], P["zeta_H"]
_mu, _L_t, _k_t, _k_l, _c_t, _bore = P["mass_ratio"], P["L_t"], P["k_t"], P["k_l"], P["c_t"], P["bore"]


@njit(fastmath=False, cache=True)
def design(p):
    """Per-design constants from one parameter row, as a tuple."""
    m_pis, m_pin, I_pis, a, b, L = p[_m_pis], p[_m_pin], p[_I_pis], p[_a], p[_b], p[_L]
    m_eq = m_pis + m_pin
    m_t = p[_mu] * m_eq
    L_t = p[_L_t]
    m11 = m_pis * (1.0 - b / L) + (m_pin + m_t) * (1.0 - a / L)
    m12 = m_pis * b / L + (m_pin + m_t) * a / L
    m21 = I_pis / L + m_pis * (a - b) * (1.0 - b / L)
    m22 = -I_pis / L + m_pis * (a - b) * b / L
    det = m11 * m22 - m12 * m21
    k11, k12, k21, k22 = m22 / det, -m12 / det, -m21 / det, m11 / det  # for eom="pistonnes"
    u1 = (1.0 - a / L) * k11 + (a / L) * k21
    u2 = (1.0 - a / L) * k12 + (a / L) * k22
    c_H0 = 2.0 * p[_zeta_H] * math.sqrt(1.5 * p[_k_H] * m_eq)
    return (
        m_t,
        m_eq + m_t,
        L,
        a,
        p[_c],
        p[_k_H],
        p[_zeta_H],
        m_eq,
        m11,
        m12,
        m21,
        m22,
        m_t * L_t * L_t,
        L_t,
        m_t * L_t,
        p[_k_t],
        p[_k_l],
        p[_c_t],
        p[_C_p],
        (p[_C_g] - p[_C_p]) * m_pis,
        0.5 * p[_bore],
        k11,
        k12,
        k21,
        k22,
        u1,
        u2,
        c_H0,
    )


@njit(fastmath=False, cache=True)
def hertz(e, e_d, c, k_H, zeta_H, m_eq):
    """(W, F): corner load W = max(0, k_H delta^1.5 + c_H(delta) delta_dot) [N] for
    delta = |e| - c > 0, c_H = 2 zeta_H sqrt(1.5 k_H delta^0.5 m_eq); F = lateral force."""
    delta = abs(e) - c
    if delta <= 0.0:
        return 0.0, 0.0
    side = -1.0 if e < 0.0 else 1.0
    root = math.sqrt(delta)
    c_H = 2.0 * zeta_H * math.sqrt(1.5 * k_H * root * m_eq)
    W = max(k_H * delta * root + c_H * side * e_d, 0.0)
    return W, -side * W


@njit(fastmath=False, cache=True)
def accelerations(q0, q1, q2, v0, v1, v2, A, tan_phi, F_G, d):
    """(e_t_dd, e_b_dd, gamma_dd, W_top, W_bottom, sin gamma): MODEL.md §4, Cramer's rule."""
    (
        m_t,
        M_r,
        L,
        a,
        c,
        k_H,
        zeta_H,
        m_eq,
        m11,
        m12,
        m21,
        m22,
        m33,
        L_t,
        mL,
        k_t,
        k_l,
        c_t,
        C_p,
        ms_g,
        half_bore,
        k11,
        k12,
        k21,
        k22,
        u1,
        u2,
        c_H0,
    ) = d
    W_t, F_t = hertz(q0, v0, c, k_H, zeta_H, m_eq)
    W_b, F_b = hertz(q1, v1, c, k_H, zeta_H, m_eq)
    sg = math.sin(q2)
    cg = math.cos(q2)
    rel = q2 - (q0 - q1) / L
    rel_d = v2 - (v0 - v1) / L
    M_t = k_t * rel**3 + k_l * rel + c_t * rel_d
    f1 = (F_G + M_r * A) * tan_phi + mL * v2 * v2 * (cg * tan_phi - sg) + F_t + F_b
    f2 = a * F_t - (L - a) * F_b + M_t - C_p * F_G + ms_g * A
    f3 = -mL * A * sg - M_t
    m13 = -mL * (cg + sg * tan_phi)
    m23 = 0.0
    m31 = -mL * (1.0 - a / L) * cg
    m32 = -mL * (a / L) * cg
    x1, x2, x3 = _cramer(m11, m12, m13, m21, m22, m23, m31, m32, m33, f1, f2, f3)
    return x1, x2, x3, W_t, W_b, sg


@njit(fastmath=False, cache=True)
def hertz_pistonnes(e, e_d, c, k_H, c_H0):
    delta = abs(e) - c
    if delta > 0.0:
        side = -1.0 if e < 0.0 else 1.0
        root = math.sqrt(delta)
        W = max(k_H * delta * root + c_H0 * math.sqrt(root) * (side * e_d), 0.0)
        return W, -side * W
    return 0.0, 0.0


@njit(fastmath=False, cache=True)
def accelerations_pistonnes(q0, q1, q2, v0, v1, v2, A, tan_phi, F_G, d):
    """As :func:`accelerations`, in pistonnes' operation order (kernels/eom.py)."""
    (
        m_t,
        M_r,
        L,
        a,
        c,
        k_H,
        zeta_H,
        m_eq,
        m11,
        m12,
        m21,
        m22,
        m33,
        L_t,
        mL,
        k_t,
        k_l,
        c_t,
        C_p,
        ms_g,
        half_bore,
        k11,
        k12,
        k21,
        k22,
        u1,
        u2,
        c_H0,
    ) = d
    W_t, F_t = hertz_pistonnes(q0, v0, c, k_H, c_H0)
    W_b, F_b = hertz_pistonnes(q1, v1, c, k_H, c_H0)
    sg = math.sin(q2)
    cg = math.cos(q2)
    rel = q2 - (q0 - q1) / L
    rel_d = v2 - (v0 - v1) / L
    M_t = (k_t * rel * rel + k_l) * rel + c_t * rel_d
    f1 = (F_G + M_r * A) * tan_phi + mL * v2 * v2 * (cg * tan_phi - sg) + F_t + F_b
    f2 = a * F_t - (L - a) * F_b + M_t - C_p * F_G + ms_g * A
    f3 = -mL * A * sg - M_t
    cs = cg + sg * tan_phi
    gdd = (f3 / mL + cg * (u1 * f1 + u2 * f2)) / (L_t * (1.0 - m_t * u1 * cg * cs))
    f1 = f1 + mL * cs * gdd
    return k11 * f1 + k12 * f2, k21 * f1 + k22 * f2, gdd, W_t, W_b, sg


@njit(fastmath=False, cache=True)
def bisect(guess, new, lo, hi):
    """One bracketing step of a stalled component: (next guess, lo, hi)."""
    if new > guess:
        lo = max(lo, guess)
    else:
        hi = min(hi, guess)
    if lo > -BRACKET_OPEN and hi < BRACKET_OPEN:
        return 0.5 * (lo + hi), lo, hi
    return guess + 0.5 * (new - guess), lo, hi


@njit(fastmath=False, cache=True)
def wall_side(e, c):
    if e > c:
        return 1
    if e < -c:
        return -1
    return 0


@njit(parallel=True, fastmath=False, cache=True)
def integrate(
    params, drive, dt, tol, atol, max_iter, n_steps, eom, q_out, qd_out, metrics, evals, maxiter_steps, diverged, traj
):
    """Fill q_out, qd_out [N, 3], metrics [N, N_METRICS], evals, maxiter_steps [N],
    diverged [N] and traj[:n_rec] ([n_rec, n_steps + 1, 3], n_rec = 0 for none)."""
    n_rec = traj.shape[0]
    h_half = 0.5 * dt
    h2_quarter = 0.25 * dt * dt
    for i in prange(params.shape[0]):
        d = design(params[i])
        c, m_eq, L, a, L_t, C_p, half_bore = d[4], d[7], d[2], d[3], d[13], d[18], d[20]
        bound = DIVERGENCE_FACTOR * c
        q0 = q1 = q2 = v0 = v1 = v2 = 0.0
        if eom == 0:
            a0, a1, a2, W_t, W_b, sg = accelerations(q0, q1, q2, v0, v1, v2, drive[0, 0], drive[0, 1], drive[0, 2], d)
        else:
            a0, a1, a2, W_t, W_b, sg = accelerations_pistonnes(
                q0, q1, q2, v0, v1, v2, drive[0, 0], drive[0, 1], drive[0, 2], d
            )
        p0, p1, p2 = a0, a1, a2  # acceleration at step n - 1
        r0, r1, r2 = a0, a1, a2  # n - 2
        s0, s1, s2 = a0, a1, a2  # n - 3
        u0, u1, u2 = a0, a1, a2  # n - 4
        sev_t = sev_b = imp_t = imp_b = con_t = con_b = energy = slap = force = gpeak = rpeak = 0.0
        bore_min = 1.0e30
        side_top = side_bottom = last_top = last_bottom = 0
        power_prev = 0.0
        n_evals = 0
        n_maxiter = 0
        if i < n_rec:
            traj[i, 0, 0] = q0
            traj[i, 0, 1] = q1
            traj[i, 0, 2] = q2
        for n in range(n_steps):
            # metrics of the state at step n
            sev_t = max(sev_t, abs(a0))
            sev_b = max(sev_b, abs(a1))
            force = max(force, max(W_t, W_b))
            s_t = wall_side(q0, c)
            s_b = wall_side(q1, c)
            rate_t = s_t * v0
            rate_b = s_b * v1
            if s_t != 0 and s_t != side_top:
                con_t += 1.0
                slap += 0.5 * m_eq * rate_t * rate_t
                if last_top != 0 and last_top != s_t:
                    imp_t += 1.0
                last_top = s_t
            if s_b != 0 and s_b != side_bottom:
                con_b += 1.0
                slap += 0.5 * m_eq * rate_b * rate_b
                if last_bottom != 0 and last_bottom != s_b:
                    imp_b += 1.0
                last_bottom = s_b
            side_top = s_t
            side_bottom = s_b
            power = W_t * rate_t + W_b * rate_b
            energy += 0.5 * dt * (power_prev + power)
            power_prev = power
            beta = (q0 - q1) / L
            gpeak = max(gpeak, abs(q2))
            rpeak = max(rpeak, abs(q2 - beta))
            e_pin = (1.0 - a / L) * q0 + (a / L) * q1
            bore_min = min(bore_min, half_bore - abs(e_pin + C_p - L_t * sg))

            # Newmark step n -> n + 1, fixed-point corrector
            A = drive[n + 1, 0]
            tan_phi = drive[n + 1, 1]
            F_G = drive[n + 1, 2]
            g0 = W0 * a0 + W1 * p0 + W2 * r0 + W3 * s0 + W4 * u0  # predictor: quartic extrapolation
            g1 = W0 * a1 + W1 * p1 + W2 * r1 + W3 * s1 + W4 * u1
            g2 = W0 * a2 + W1 * p2 + W2 * r2 + W3 * s2 + W4 * u2
            n0, n1, n2 = q0, q1, q2
            w0, w1, w2 = v0, v1, v2
            converged = False
            it = 0
            lo0 = lo1 = lo2 = -OPEN
            hi0 = hi1 = hi2 = OPEN
            while it < max_iter and not converged:
                n0 = q0 + dt * v0 + h2_quarter * (a0 + g0)
                n1 = q1 + dt * v1 + h2_quarter * (a1 + g1)
                n2 = q2 + dt * v2 + h2_quarter * (a2 + g2)
                w0 = v0 + h_half * (a0 + g0)
                w1 = v1 + h_half * (a1 + g1)
                w2 = v2 + h_half * (a2 + g2)
                if eom == 0:
                    x0, x1, x2, W_t, W_b, sg = accelerations(n0, n1, n2, w0, w1, w2, A, tan_phi, F_G, d)
                else:
                    x0, x1, x2, W_t, W_b, sg = accelerations_pistonnes(n0, n1, n2, w0, w1, w2, A, tan_phi, F_G, d)
                it += 1
                converged = (
                    abs(x0 - g0) <= tol * abs(x0) + atol
                    and abs(x1 - g1) <= tol * abs(x1) + atol
                    and abs(x2 - g2) <= tol * abs(x2) + atol
                )
                if converged or it < BRACKET_AFTER:
                    g0, g1, g2 = x0, x1, x2
                else:  # stalled: bracket each component by the residual's sign, bisect
                    g0, lo0, hi0 = bisect(g0, x0, lo0, hi0)
                    g1, lo1, hi1 = bisect(g1, x1, lo1, hi1)
                    g2, lo2, hi2 = bisect(g2, x2, lo2, hi2)
            n_evals += it
            if not converged:
                n_maxiter += 1
            q0, q1, q2 = n0, n1, n2
            v0, v1, v2 = w0, w1, w2
            u0, u1, u2 = s0, s1, s2
            s0, s1, s2 = r0, r1, r2
            r0, r1, r2 = p0, p1, p2
            p0, p1, p2 = a0, a1, a2
            a0, a1, a2 = g0, g1, g2
            if i < n_rec:
                traj[i, n + 1, 0] = q0
                traj[i, n + 1, 1] = q1
                traj[i, n + 1, 2] = q2
            healthy = (
                abs(q0) < bound
                and abs(q1) < bound
                and math.isfinite(q2)
                and math.isfinite(v0)
                and math.isfinite(v1)
                and math.isfinite(v2)
                and math.isfinite(a0)
                and math.isfinite(a1)
                and math.isfinite(a2)
            )
            if not healthy:
                diverged[i] = True
                break

        q_out[i, 0], q_out[i, 1], q_out[i, 2] = q0, q1, q2
        qd_out[i, 0], qd_out[i, 1], qd_out[i, 2] = v0, v1, v2
        m = metrics[i]
        m[0], m[1], m[2], m[3], m[4], m[5] = sev_t, sev_b, imp_t, imp_b, con_t, con_b
        m[6], m[7], m[8], m[9], m[10], m[11] = energy, slap, force, gpeak, rpeak, bore_min
        evals[i] = n_evals
        maxiter_steps[i] = n_maxiter


def run(params, drive_table, dt, tol, atol, max_iter, n_steps, record=False, threads=None, eom="cramer") -> dict:
    """Integrate every design of ``params`` [N, P] over ``n_steps`` of ``drive_table``
    from MODEL.md §5's start; ``threads`` sets Numba's thread count for this call."""
    params = np.ascontiguousarray(params, dtype=np.float64)
    drive = np.ascontiguousarray(drive_table, dtype=np.float64)
    if drive.shape[0] < n_steps + 1:
        raise ValueError(f"the drive table has {drive.shape[0]} rows, {n_steps + 1} needed")
    n = len(params)
    q = np.zeros((n, 3))
    qd = np.zeros((n, 3))
    metrics = np.zeros((n, N_METRICS))
    evals = np.zeros(n, dtype=np.int64)
    maxiter_steps = np.zeros(n, dtype=np.int64)
    diverged = np.zeros(n, dtype=np.bool_)
    traj = np.full((n if record else 0, n_steps + 1, 3), np.nan)
    previous = numba.get_num_threads()
    if threads:
        numba.set_num_threads(int(threads))
    try:
        integrate(
            params,
            drive,
            float(dt),
            float(tol),
            float(atol),
            int(max_iter),
            int(n_steps),
            EOMS[eom],
            q,
            qd,
            metrics,
            evals,
            maxiter_steps,
            diverged,
            traj,
        )
    finally:
        numba.set_num_threads(previous)
    out = dict(q=q, qd=qd, metrics=metrics, evals=int(evals.sum()), maxiter_steps=maxiter_steps, diverged=diverged)
    if record:
        out["traj"] = traj
    return out
