"""JAX peer: ``jax.vmap`` over designs of a per-design ``lax.scan`` over steps, the
corrector a ``lax.while_loop``; float64 (``jax_enable_x64``), jit-compiled. Runs on
JAX's default backend, or the one ``run(..., backend="cpu" | "gpu")`` names.

MODEL.md §4-5 as a JAX user would write it: per design the mass matrix M(q) and
right-hand side f(q, q_dot) of the 3-DOF piston are formed entry by entry and the 3x3
system solved by Cramer's rule. Newmark average acceleration with pistonnes' fixed-point
corrector: predictor a0 = the quartic extrapolation 5 a_n - 10 a_{n-1} + 10 a_{n-2} - 5 a_{n-3} + a_{n-4} (common.PREDICTOR_WEIGHTS); iterate until every component changes by at
most tol |a| + atol or max_iter is reached; the accepted state is the one built from the
last iterate, the acceleration the one evaluated there; like pistonnes (since fb15fd1),
a design still unconverged after BRACKET_AFTER = 8 iterations brackets each component
by the residual's sign and bisects. Under vmap the while_loop runs
until every design of the batch has converged, each design keeping the values of its
own last iteration (vmap's batched while_loop selects per design), so the result per
design is that of its own loop. pistonnes' per-step metric work is carried through the
scan. A design whose state becomes non-finite or leaves 100 clearances is flagged
(``diverged``) and integrated on (a scan cannot stop one design).

``eom="pistonnes"`` replaces Cramer's rule by pistonnes' own operation order (the
Schur elimination of kernels/eom.py as of commit fb15fd1), a diagnostic for
benchmarks/peers/check.py.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from pistonnes.model.layout import DIVERGENCE_FACTOR, P

from .common import BRACKET_AFTER, BRACKET_OPEN, N_METRICS, OPEN, PREDICTOR_WEIGHTS, M, cramer_solve3

jax.config.update("jax_enable_x64", True)


def design(p):
    """Per-design constants from one parameter row [P] (a dict of scalars)."""
    m_pis, m_pin, I_pis, a, b, L = (p[P[k]] for k in ("m_pis", "m_pin", "I_pis", "a", "b", "L"))
    m_eq = m_pis + m_pin
    m_t = p[P["mass_ratio"]] * m_eq
    L_t = p[P["L_t"]]
    d = dict(
        m_t=m_t,
        M_r=m_eq + m_t,
        L=L,
        a=a,
        c=p[P["clearance"]],
        k_H=p[P["k_H"]],
        zeta_H=p[P["zeta_H"]],
        m_eq=m_eq,
        m11=m_pis * (1 - b / L) + (m_pin + m_t) * (1 - a / L),
        m12=m_pis * b / L + (m_pin + m_t) * a / L,
        m21=I_pis / L + m_pis * (a - b) * (1 - b / L),
        m22=-I_pis / L + m_pis * (a - b) * b / L,
        m33=m_t * L_t * L_t,
        L_t=L_t,
        mL=m_t * L_t,
        k_t=p[P["k_t"]],
        k_l=p[P["k_l"]],
        c_t=p[P["c_t"]],
        C_p=p[P["C_p"]],
        ms_g=(p[P["C_g"]] - p[P["C_p"]]) * m_pis,
        half_bore=0.5 * p[P["bore"]],
    )
    # for eom="pistonnes": the inverse of the piston block and its pin row
    det = d["m11"] * d["m22"] - d["m12"] * d["m21"]
    d.update(k11=d["m22"] / det, k12=-d["m12"] / det, k21=-d["m21"] / det, k22=d["m11"] / det)
    d.update(u1=(1.0 - a / L) * d["k11"] + (a / L) * d["k21"], u2=(1.0 - a / L) * d["k12"] + (a / L) * d["k22"])
    d["c_H0"] = 2.0 * d["zeta_H"] * jnp.sqrt(1.5 * d["k_H"] * m_eq)
    return d


def hertz(e, e_d, d):
    """(W, F): corner load W = max(0, k_H delta^1.5 + c_H(delta) delta_dot) [N] for
    delta = |e| - c > 0, c_H = 2 zeta_H sqrt(1.5 k_H delta^0.5 m_eq); F = lateral force."""
    delta = jnp.abs(e) - d["c"]
    touching = delta > 0
    dp = jnp.where(touching, delta, 0.0)
    side = jnp.where(e < 0, -1.0, 1.0)
    root = jnp.sqrt(dp)
    c_H = 2.0 * d["zeta_H"] * jnp.sqrt(1.5 * d["k_H"] * root * d["m_eq"])
    W = jnp.where(touching, jnp.maximum(d["k_H"] * dp * root + c_H * side * e_d, 0.0), 0.0)
    return W, -side * W


def accelerations(q, v, drv, d):
    """(q_dd [3], W_top, W_bottom, sin gamma): MODEL.md §4, Cramer's rule."""
    A, tan_phi, F_G = drv[0], drv[1], drv[2]
    W_t, F_t = hertz(q[0], v[0], d)
    W_b, F_b = hertz(q[1], v[1], d)
    sg, cg = jnp.sin(q[2]), jnp.cos(q[2])
    L, a, mL = d["L"], d["a"], d["mL"]
    rel = q[2] - (q[0] - q[1]) / L
    rel_d = v[2] - (v[0] - v[1]) / L
    M_t = d["k_t"] * rel**3 + d["k_l"] * rel + d["c_t"] * rel_d
    f1 = (F_G + d["M_r"] * A) * tan_phi + mL * v[2] * v[2] * (cg * tan_phi - sg) + F_t + F_b
    f2 = a * F_t - (L - a) * F_b + M_t - d["C_p"] * F_G + d["ms_g"] * A
    f3 = -mL * A * sg - M_t
    m11, m12, m13 = d["m11"], d["m12"], -mL * (cg + sg * tan_phi)
    m21, m22, m23 = d["m21"], d["m22"], 0.0
    m31, m32, m33 = -mL * (1 - a / L) * cg, -mL * (a / L) * cg, d["m33"]
    x1, x2, x3 = cramer_solve3(m11, m12, m13, m21, m22, m23, m31, m32, m33, f1, f2, f3)
    return jnp.stack([x1, x2, x3]), W_t, W_b, sg


def accelerations_pistonnes(q, v, drv, d):
    """As :func:`accelerations`, in pistonnes' operation order (kernels/eom.py)."""
    A, tan_phi, F_G = drv[0], drv[1], drv[2]

    def load(e, e_d):
        delta = jnp.abs(e) - d["c"]
        touching = delta > 0
        dp = jnp.where(touching, delta, 0.0)
        side = jnp.where(e < 0, -1.0, 1.0)
        root = jnp.sqrt(dp)
        W = jnp.where(touching, jnp.maximum(d["k_H"] * dp * root + d["c_H0"] * jnp.sqrt(root) * (side * e_d), 0.0), 0.0)
        return W, -side * W

    W_t, F_t = load(q[0], v[0])
    W_b, F_b = load(q[1], v[1])
    sg, cg = jnp.sin(q[2]), jnp.cos(q[2])
    L, a, mL = d["L"], d["a"], d["mL"]
    rel = q[2] - (q[0] - q[1]) / L
    rel_d = v[2] - (v[0] - v[1]) / L
    M_t = (d["k_t"] * rel * rel + d["k_l"]) * rel + d["c_t"] * rel_d
    f1 = (F_G + d["M_r"] * A) * tan_phi + mL * v[2] * v[2] * (cg * tan_phi - sg) + F_t + F_b
    f2 = a * F_t - (L - a) * F_b + M_t - d["C_p"] * F_G + d["ms_g"] * A
    f3 = -mL * A * sg - M_t
    cs = cg + sg * tan_phi
    gamma_dd = (f3 / mL + cg * (d["u1"] * f1 + d["u2"] * f2)) / (d["L_t"] * (1.0 - d["m_t"] * d["u1"] * cg * cs))
    f1 = f1 + mL * cs * gamma_dd
    return jnp.stack([d["k11"] * f1 + d["k12"] * f2, d["k21"] * f1 + d["k22"] * f2, gamma_dd]), W_t, W_b, sg


EOMS = {"cramer": accelerations, "pistonnes": accelerations_pistonnes}


def wall_side(e, c):
    return jnp.where(e > c, 1, jnp.where(e < -c, -1, 0))


def accumulate(vals, walls, power_prev, q, v, acc, W_t, W_b, sg, d, dt):
    """pistonnes' per-step metric work (kernels/metrics.py): returns (vals, walls, power).
    walls = (side_top, side_bottom, last_top, last_bottom)."""
    mx = lambda name, x: vals.at[M[name]].max(x)  # noqa: E731
    vals = mx("severity_top", jnp.abs(acc[0]))
    vals = mx("severity_bottom", jnp.abs(acc[1]))
    vals = mx("force_peak", jnp.maximum(W_t, W_b))
    sides, lasts = [], []
    power = 0.0
    for j, (W, end) in enumerate(((W_t, "top"), (W_b, "bottom"))):
        side = wall_side(q[j], d["c"])
        rate = side * v[j]
        onset = (side != 0) & (side != walls[j])
        last = walls[2 + j]
        vals = vals.at[M["contacts_" + end]].add(jnp.where(onset, 1.0, 0.0))
        vals = vals.at[M["slap_ke"]].add(jnp.where(onset, 0.5 * d["m_eq"] * rate * rate, 0.0))
        vals = vals.at[M["impacts_" + end]].add(jnp.where(onset & (last != 0) & (last != side), 1.0, 0.0))
        sides.append(side)
        lasts.append(jnp.where(onset, side, last))
        power = power + W * rate
    vals = vals.at[M["energy"]].add(0.5 * dt * (power_prev + power))
    beta = (q[0] - q[1]) / d["L"]
    vals = mx("gamma_peak", jnp.abs(q[2]))
    vals = mx("rel_angle_peak", jnp.abs(q[2] - beta))
    e_pin = (1 - d["a"] / d["L"]) * q[0] + (d["a"] / d["L"]) * q[1]
    vals = vals.at[M["bore_min"]].min(d["half_bore"] - jnp.abs(e_pin + d["C_p"] - d["L_t"] * sg))
    return vals, jnp.stack(sides + lasts), power


def simulate(p, drive, dt, tol, atol, max_iter, n_steps, record, eom):
    """One design over n_steps of drive [n_steps + 1, 3], from rest, centred."""
    acc_of = EOMS[eom]
    d = design(p)
    h_half, h2_quarter = 0.5 * dt, 0.25 * dt * dt
    bound = DIVERGENCE_FACTOR * d["c"]
    q = jnp.zeros(3, dtype=jnp.float64)
    v = jnp.zeros(3, dtype=jnp.float64)
    acc, W_t, W_b, sg = acc_of(q, v, drive[0], d)
    vals = jnp.zeros(N_METRICS, dtype=jnp.float64).at[M["bore_min"]].set(1.0e30)
    walls = jnp.zeros(4, dtype=jnp.int64)
    zero_i = jnp.zeros((), dtype=jnp.int64)
    weights = jnp.asarray(PREDICTOR_WEIGHTS, dtype=jnp.float64)
    previous = jnp.tile(acc, (len(PREDICTOR_WEIGHTS) - 1, 1))  # rows a_(n-1), a_(n-2), ...
    carry = (
        q,
        v,
        acc,
        previous,
        W_t,
        W_b,
        sg,
        vals,
        walls,
        jnp.zeros((), jnp.float64),
        zero_i,
        zero_i,
        jnp.zeros((), bool),
    )

    def step(carry, drv):
        q, v, acc, previous, W_t, W_b, sg, vals, walls, power, evals, maxiter_steps, diverged = carry
        vals, walls, power = accumulate(vals, walls, power, q, v, acc, W_t, W_b, sg, d, dt)

        def iterate(s, bracket):
            it, _, guess, lo, hi = s[:5]
            q1 = q + dt * v + h2_quarter * (acc + guess)
            v1 = v + h_half * (acc + guess)
            new, W_t, W_b, sg = acc_of(q1, v1, drv, d)
            converged = jnp.all(jnp.abs(new - guess) <= tol * jnp.abs(new) + atol)
            if bracket:  # stalled: bracket each component by the residual's sign, bisect
                up = new > guess
                lo = jnp.where(~converged & up, jnp.maximum(lo, guess), lo)
                hi = jnp.where(~converged & ~up, jnp.minimum(hi, guess), hi)
                closed = (lo > -BRACKET_OPEN) & (hi < BRACKET_OPEN)
                new = jnp.where(converged, new, jnp.where(closed, 0.5 * (lo + hi), guess + 0.5 * (new - guess)))
            return it + 1, converged, new, lo, hi, q1, v1, W_t, W_b, sg

        # iterations 1 .. BRACKET_AFTER - 1 take the new acceleration as the next guess;
        # from iteration BRACKET_AFTER on, an unconverged step brackets and bisects.
        # Two loops, so that under vmap the bracketing work is only done at the (rare)
        # steps where some design of the batch needs it.
        plain_limit = jnp.minimum(max_iter, BRACKET_AFTER - 1)
        guess = weights[0] * acc + weights[1:] @ previous  # predictor: polynomial extrapolation
        open_ = jnp.full(3, OPEN, dtype=jnp.float64)
        s = (zero_i, jnp.zeros((), bool), guess, -open_, open_, q, v, W_t, W_b, sg)
        s = lax.while_loop(lambda s: (s[0] < plain_limit) & ~s[1], lambda s: iterate(s, False), s)
        s = lax.while_loop(lambda s: (s[0] < max_iter) & ~s[1], lambda s: iterate(s, True), s)
        it, converged, new, _, _, q1, v1, W_t, W_b, sg = s
        healthy = (
            (jnp.abs(q1[0]) < bound)
            & (jnp.abs(q1[1]) < bound)
            & jnp.isfinite(q1[2])
            & jnp.all(jnp.isfinite(v1))
            & jnp.all(jnp.isfinite(new))
        )
        previous = jnp.concatenate([acc[None], previous[:-1]])
        carry = (
            q1,
            v1,
            new,
            previous,
            W_t,
            W_b,
            sg,
            vals,
            walls,
            power,
            evals + it,
            maxiter_steps + (~converged).astype(jnp.int64),
            diverged | ~healthy,
        )
        return carry, (q1 if record else None)

    carry, ys = lax.scan(step, carry, drive[1 : n_steps + 1])
    q, v, *_, vals, walls, power, evals, maxiter_steps, diverged = carry
    out = dict(q=q, qd=v, metrics=vals, evals=evals, maxiter_steps=maxiter_steps, diverged=diverged)
    if record:
        out["traj"] = jnp.concatenate([jnp.zeros((1, 3), jnp.float64), ys])
    return out


@functools.partial(jax.jit, static_argnames=("n_steps", "record", "eom"))
def integrate(params, drive, dt, tol, atol, max_iter, n_steps, record=False, eom="cramer"):
    """vmap of :func:`simulate` over the rows of params [N, P]; evals summed."""
    out = jax.vmap(lambda p: simulate(p, drive, dt, tol, atol, max_iter, n_steps, record, eom))(params)
    out["evals"] = out["evals"].sum()
    return out


def run(
    params, drive_table, dt, tol, atol, max_iter, n_steps, record=False, backend=None, to_numpy=True, eom="cramer"
) -> dict:
    """Integrate every design of ``params`` [N, P] over ``n_steps`` of ``drive_table``
    from MODEL.md §5's start, on ``backend`` (None: JAX's default). With to_numpy=False
    the results stay on the device, not yet synchronised (call block_until_ready)."""
    device = jax.devices(backend)[0] if backend else jax.devices()[0]
    drive = np.asarray(drive_table, dtype=np.float64)[: n_steps + 1]
    if drive.shape[0] < n_steps + 1:
        raise ValueError(f"the drive table has {drive.shape[0]} rows, {n_steps + 1} needed")
    params_d = jax.device_put(np.asarray(params, dtype=np.float64), device)
    drive_d = jax.device_put(drive, device)
    out = integrate(
        params_d, drive_d, float(dt), float(tol), float(atol), int(max_iter), int(n_steps), bool(record), eom
    )
    if not to_numpy:
        return out
    out = {k: np.asarray(jax.block_until_ready(x)) for k, x in out.items()}
    out["evals"] = int(out["evals"])
    return out
