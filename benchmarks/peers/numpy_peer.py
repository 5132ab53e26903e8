"""NumPy peer: every design's state is an array of shape [N]; a Python loop over steps.

MODEL.md §4-5, written as a NumPy user would: the mass matrix M(q) and right-hand side
f(q, q_dot) of the 3-DOF piston are assembled entry by entry as [N] arrays and the 3x3
system is solved by Cramer's rule (vectorised over designs). Newmark average
acceleration with pistonnes' fixed-point corrector: predictor a0 = the quartic extrapolation 5 a_n - 10 a_{n-1} + 10 a_{n-2} - 5 a_{n-3} + a_{n-4} (common.PREDICTOR_WEIGHTS);
iterate until every component changes by at most tol |a| + atol or max_iter is reached;
the accepted state is the one built from the last iterate, the acceleration the one
evaluated there. Like pistonnes (since fb15fd1), a design still unconverged after
BRACKET_AFTER = 8 iterations brackets each component by the residual's sign and bisects.

Lockstep corrector: each sweep evaluates the forces of *all* N designs (no compaction);
designs that have converged are masked (np.where) so that their accepted state and
acceleration stay those of their own last iteration, exactly as one thread per design
would have them. The sweeps of a step stop when every design has converged (or at
max_iter). ``evals`` counts each design's own iterations (comparable with pistonnes'
S_EVALS); ``sweeps`` counts the lockstep sweeps, each of which costs N evaluations.

``eom="pistonnes"`` replaces Cramer's rule by pistonnes' own operation order (the
Schur elimination of kernels/eom.py as of commit fb15fd1): a diagnostic that showed
the algorithm to be the same bit for bit, since the response amplifies rounding
differences (benchmarks/peers/check.py).

Divergence (a non-finite state or |e| > 100 clearances) is flagged per design; the
design keeps being integrated (pistonnes stops its thread there).
"""

from __future__ import annotations

import numpy as np

from pistonnes.model.layout import DIVERGENCE_FACTOR, P

from .common import BRACKET_AFTER, BRACKET_OPEN, N_METRICS, OPEN, PREDICTOR_WEIGHTS, M, cramer_solve3


class Design:
    """Per-design constants, [N] arrays, from the parameter table."""

    def __init__(self, params: np.ndarray):
        col = lambda name: np.ascontiguousarray(params[:, P[name]], dtype=np.float64)  # noqa: E731
        m_pis, m_pin, I_pis = col("m_pis"), col("m_pin"), col("I_pis")
        a, b, L = col("a"), col("b"), col("L")
        self.a, self.L, self.C_p = a, L, col("C_p")
        self.c, self.k_H = col("clearance"), col("k_H")
        self.m_eq = m_pis + m_pin
        self.m_t = col("mass_ratio") * self.m_eq
        self.M_r = self.m_eq + self.m_t
        self.L_t = col("L_t")
        self.mL = self.m_t * self.L_t
        self.k_t, self.k_l, self.c_t = col("k_t"), col("k_l"), col("c_t")
        self.zeta_H = col("zeta_H")
        self.ms_g = (col("C_g") - self.C_p) * m_pis
        self.half_bore = 0.5 * col("bore")
        # constant entries of the mass matrix (MODEL.md §4, rows 1-2 and m33)
        self.m11 = m_pis * (1 - b / L) + (m_pin + self.m_t) * (1 - a / L)
        self.m12 = m_pis * b / L + (m_pin + self.m_t) * a / L
        self.m21 = I_pis / L + m_pis * (a - b) * (1 - b / L)
        self.m22 = -I_pis / L + m_pis * (a - b) * b / L
        self.m33 = self.m_t * self.L_t**2
        # for eom="pistonnes": the inverse of the piston block and its pin row
        det = self.m11 * self.m22 - self.m12 * self.m21
        self.k11, self.k12, self.k21, self.k22 = self.m22 / det, -self.m12 / det, -self.m21 / det, self.m11 / det
        self.u1 = (1.0 - a / L) * self.k11 + (a / L) * self.k21
        self.u2 = (1.0 - a / L) * self.k12 + (a / L) * self.k22
        self.c_H0 = 2.0 * self.zeta_H * np.sqrt(1.5 * self.k_H * self.m_eq)


def hertz(e, e_d, d: Design):
    """Corner load W >= 0 [N] of the wall skirt end e presses, and the lateral force on
    the piston: W = max(0, k_H delta^1.5 + c_H(delta) delta_dot) for delta = |e| - c > 0,
    c_H(delta) = 2 zeta_H sqrt(1.5 k_H delta^0.5 m_eq)."""
    delta = np.abs(e) - d.c
    touching = delta > 0
    dp = np.where(touching, delta, 0.0)
    side = np.where(e < 0, -1.0, 1.0)  # +1 thrust wall, -1 anti-thrust
    root = np.sqrt(dp)
    c_H = 2.0 * d.zeta_H * np.sqrt(1.5 * d.k_H * root * d.m_eq)
    W = np.where(touching, np.maximum(d.k_H * dp * root + c_H * side * e_d, 0.0), 0.0)
    return W, -side * W


def accelerations(q, v, A, tan_phi, F_G, d: Design):
    """q_dd [3 x N] at states q, v ([3 x N] each) under drive (A = ydd + g, tan_phi, F_G);
    also the two corner loads and sin(gamma)."""
    e_t, e_b, gamma = q
    W_t, F_t = hertz(e_t, v[0], d)
    W_b, F_b = hertz(e_b, v[1], d)
    sg, cg = np.sin(gamma), np.cos(gamma)
    rel = gamma - (e_t - e_b) / d.L
    rel_d = v[2] - (v[0] - v[1]) / d.L
    M_t = d.k_t * rel**3 + d.k_l * rel + d.c_t * rel_d
    f1 = (F_G + d.M_r * A) * tan_phi + d.mL * v[2] ** 2 * (cg * tan_phi - sg) + F_t + F_b
    f2 = d.a * F_t - (d.L - d.a) * F_b + M_t - d.C_p * F_G + d.ms_g * A
    f3 = -d.mL * A * sg - M_t
    m11, m12, m13 = d.m11, d.m12, -d.mL * (cg + sg * tan_phi)
    m21, m22, m23 = d.m21, d.m22, 0.0
    m31, m32, m33 = -d.mL * (1 - d.a / d.L) * cg, -d.mL * (d.a / d.L) * cg, d.m33
    # Cramer's rule
    x1, x2, x3 = cramer_solve3(m11, m12, m13, m21, m22, m23, m31, m32, m33, f1, f2, f3)
    return np.stack([x1, x2, x3]), W_t, W_b, sg


def hertz_pistonnes(e, e_d, d: Design):
    delta = np.abs(e) - d.c
    touching = delta > 0
    dp = np.where(touching, delta, 0.0)
    side = np.where(e < 0, -1.0, 1.0)
    root = np.sqrt(dp)
    W = np.where(touching, np.maximum(d.k_H * dp * root + d.c_H0 * np.sqrt(root) * (side * e_d), 0.0), 0.0)
    return W, -side * W


def accelerations_pistonnes(q, v, A, tan_phi, F_G, d: Design):
    """As :func:`accelerations`, in pistonnes' operation order (kernels/eom.py)."""
    W_t, F_t = hertz_pistonnes(q[0], v[0], d)
    W_b, F_b = hertz_pistonnes(q[1], v[1], d)
    sg, cg = np.sin(q[2]), np.cos(q[2])
    rel = q[2] - (q[0] - q[1]) / d.L
    rel_d = v[2] - (v[0] - v[1]) / d.L
    M_t = (d.k_t * rel * rel + d.k_l) * rel + d.c_t * rel_d
    f1 = (F_G + d.M_r * A) * tan_phi + d.mL * v[2] * v[2] * (cg * tan_phi - sg) + F_t + F_b
    f2 = d.a * F_t - (d.L - d.a) * F_b + M_t - d.C_p * F_G + d.ms_g * A
    f3 = -d.mL * A * sg - M_t
    cs = cg + sg * tan_phi
    gamma_dd = (f3 / d.mL + cg * (d.u1 * f1 + d.u2 * f2)) / (d.L_t * (1.0 - d.m_t * d.u1 * cg * cs))
    f1 = f1 + d.mL * cs * gamma_dd
    return np.stack([d.k11 * f1 + d.k12 * f2, d.k21 * f1 + d.k22 * f2, gamma_dd]), W_t, W_b, sg


EOMS = {"cramer": accelerations, "pistonnes": accelerations_pistonnes}


class Metrics:
    """pistonnes' per-step metric work (kernels/metrics.py), over one cycle."""

    def __init__(self, n: int):
        self.values = np.zeros((N_METRICS, n))
        self.values[M["bore_min"]] = 1.0e30
        self.side = np.zeros((2, n), dtype=np.int64)  # wall each end is on now: +1, -1, 0 free
        self.last = np.zeros((2, n), dtype=np.int64)  # wall each end last touched, 0 before any
        self.power = np.zeros(n)  # sum of W delta_dot at the previous step

    def accumulate(self, q, v, acc, W_t, W_b, sg, d: Design, dt: float):
        r = self.values
        np.maximum(r[M["severity_top"]], np.abs(acc[0]), out=r[M["severity_top"]])
        np.maximum(r[M["severity_bottom"]], np.abs(acc[1]), out=r[M["severity_bottom"]])
        np.maximum(r[M["force_peak"]], np.maximum(W_t, W_b), out=r[M["force_peak"]])
        power = np.zeros_like(W_t)
        for j, (W, end) in enumerate(((W_t, "top"), (W_b, "bottom"))):
            side = np.where(q[j] > d.c, 1, np.where(q[j] < -d.c, -1, 0))
            rate = side * v[j]  # delta_dot of the loaded corner, 0 when free
            onset = (side != 0) & (side != self.side[j])
            r[M["contacts_" + end]] += onset
            r[M["slap_ke"]] += np.where(onset, 0.5 * d.m_eq * rate * rate, 0.0)
            r[M["impacts_" + end]] += onset & (self.last[j] != 0) & (self.last[j] != side)
            self.last[j] = np.where(onset, side, self.last[j])
            self.side[j] = side
            power += W * rate
        r[M["energy"]] += 0.5 * dt * (self.power + power)
        self.power = power
        beta = (q[0] - q[1]) / d.L
        np.maximum(r[M["gamma_peak"]], np.abs(q[2]), out=r[M["gamma_peak"]])
        np.maximum(r[M["rel_angle_peak"]], np.abs(q[2] - beta), out=r[M["rel_angle_peak"]])
        e_pin = (1 - d.a / d.L) * q[0] + (d.a / d.L) * q[1]
        np.minimum(r[M["bore_min"]], d.half_bore - np.abs(e_pin + d.C_p - d.L_t * sg), out=r[M["bore_min"]])


def run(params, drive_table, dt, tol, atol, max_iter, n_steps, record=False, eom="cramer") -> dict:
    """Integrate every design of ``params`` [N, P] over ``n_steps`` of ``drive_table``
    from MODEL.md §5's start (centred, aligned, at rest). See the module docstring."""
    accelerations = EOMS[eom]
    d = Design(np.asarray(params, dtype=np.float64))
    drive = np.asarray(drive_table, dtype=np.float64)
    n = len(d.c)
    h, h_half, h2_quarter = dt, 0.5 * dt, 0.25 * dt * dt
    bound = DIVERGENCE_FACTOR * d.c

    q = np.zeros((3, n))
    v = np.zeros((3, n))
    acc, W_t, W_b, sg = accelerations(q, v, *drive[0], d)
    previous = [acc] * (len(PREDICTOR_WEIGHTS) - 1)  # a_(n-1), a_(n-2), ...
    metrics = Metrics(n)
    evals = 0
    sweeps = 0
    maxiter_steps = np.zeros(n, dtype=np.int64)
    diverged = np.zeros(n, dtype=bool)
    traj = [q.T.copy()] if record else None

    for step in range(n_steps):
        metrics.accumulate(q, v, acc, W_t, W_b, sg, d, dt)
        A, tan_phi, F_G = drive[step + 1]
        guess = PREDICTOR_WEIGHTS[0] * acc  # predictor: polynomial extrapolation
        for w, a_old in zip(PREDICTOR_WEIGHTS[1:], previous, strict=False):
            guess = guess + w * a_old
        q1, v1 = q, v
        active = np.ones(n, dtype=bool)
        lo = np.full((3, n), -OPEN)
        hi = np.full((3, n), OPEN)
        for iterations in range(1, max_iter + 1):
            q_try = q + h * v + h2_quarter * (acc + guess)
            v_try = v + h_half * (acc + guess)
            new, W_try_t, W_try_b, sg_try = accelerations(q_try, v_try, A, tan_phi, F_G, d)
            evals += int(active.sum())
            sweeps += 1
            # only designs still iterating take this sweep's values
            q1 = np.where(active, q_try, q1)
            v1 = np.where(active, v_try, v1)
            W_t = np.where(active, W_try_t, W_t)
            W_b = np.where(active, W_try_b, W_b)
            sg = np.where(active, sg_try, sg)
            converged = np.all(np.abs(new - guess) <= tol * np.abs(new) + atol, axis=0)
            nxt = new
            if iterations >= BRACKET_AFTER:
                # a stalled design: bracket each component by the residual's sign, bisect
                stalled = active & ~converged
                up = new > guess
                lo = np.where(stalled & up, np.maximum(lo, guess), lo)
                hi = np.where(stalled & ~up, np.minimum(hi, guess), hi)
                closed = (lo > -BRACKET_OPEN) & (hi < BRACKET_OPEN)
                nxt = np.where(stalled, np.where(closed, 0.5 * (lo + hi), guess + 0.5 * (new - guess)), new)
            guess = np.where(active, nxt, guess)
            active &= ~converged
            if not active.any():
                break
        maxiter_steps += active
        q, v = q1, v1
        previous = [acc] + previous[:-1]
        acc = guess
        healthy = (
            (np.abs(q[0]) < bound)
            & (np.abs(q[1]) < bound)
            & np.isfinite(q[2])
            & np.isfinite(v).all(axis=0)
            & np.isfinite(acc).all(axis=0)
        )
        diverged |= ~healthy
        if record:
            traj.append(q.T.copy())

    out = dict(
        q=q.T.copy(),
        qd=v.T.copy(),
        metrics=metrics.values.T.copy(),
        evals=evals,
        sweeps=sweeps,
        maxiter_steps=maxiter_steps,
        diverged=diverged,
    )
    if record:
        out["traj"] = np.stack(traj, axis=1)
    return out
