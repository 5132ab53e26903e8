"""The seed model's equations of motion as pistonnes coded them for the 2-DOF piston and
the one-pendulum model alone, before the model slot (kernels/eom.py at commit c3ad11d):
MODEL.md §4 rows 1-3 with the 3x3 solve written out by hand. Not an independent
derivation (newton_euler.py is one) but the operation order that the 2-DOF and
one-pendulum instances of the n-absorber code must keep, so that their results stay
those of that commit bit for bit (tests/test_model_slot.py). Warp functions; sin and cos
are pistonnes' own (kernels/trig.py), which the model slot did not change.
"""

import warp as wp

# the one-pendulum parameter row (layout.PARAMS as of that commit)
COLUMNS = "m_pis m_pin I_pis a b L C_p C_g clearance k_H zeta_H mass_ratio L_t k_t k_l c_t bore".split()
C = {name: i for i, name in enumerate(COLUMNS)}


def build(real, trig):
    """accelerations(params, i, q, v, drive, poly, with_absorber) -> (q_dd, W_t, W_b)
    for floating-point type ``real``; ``trig`` is pistonnes.kernels.trig.build(real)."""
    vec3 = wp.types.vector(3, real)
    zero = real(0.0)
    one = real(1.0)

    @wp.func
    def hertz(e: real, e_d: real, clearance: real, k_H: real, c_H0: real):
        delta = wp.abs(e) - clearance
        W = zero
        F = zero
        if delta > zero:
            side = one
            if e < zero:
                side = -one
            delta_d = side * e_d
            root = wp.sqrt(delta)
            W = wp.max(k_H * delta * root + c_H0 * wp.sqrt(root) * delta_d, zero)
            F = -side * W
        return W, F

    @wp.func
    def accelerations(
        params: wp.array2d(dtype=real),
        i: int,
        q: vec3,
        v: vec3,
        drive: vec3,
        poly: trig.SinCosPoly,
        with_absorber: int,
    ):
        m_pis = params[i, wp.static(C["m_pis"])]
        m_pin = params[i, wp.static(C["m_pin"])]
        I_pis = params[i, wp.static(C["I_pis"])]
        a = params[i, wp.static(C["a"])]
        b = params[i, wp.static(C["b"])]
        L = params[i, wp.static(C["L"])]
        m_t = zero
        if with_absorber != 0:
            m_t = params[i, wp.static(C["mass_ratio"])] * (m_pis + m_pin)
        M_r = m_pis + m_pin + m_t
        inv_L = one / L
        arm_b = L - a
        clearance = params[i, wp.static(C["clearance"])]
        k_H = params[i, wp.static(C["k_H"])]
        c_H0 = real(2.0) * params[i, wp.static(C["zeta_H"])] * wp.sqrt(real(1.5) * k_H * (m_pis + m_pin))
        m11 = m_pis * (one - b / L) + (m_pin + m_t) * (one - a / L)
        m12 = m_pis * b / L + (m_pin + m_t) * a / L
        m21 = I_pis / L + m_pis * (a - b) * (one - b / L)
        m22 = -I_pis / L + m_pis * (a - b) * b / L
        det = m11 * m22 - m12 * m21
        k11 = m22 / det
        k12 = -m12 / det
        k21 = -m21 / det
        k22 = m11 / det
        u1 = (one - a / L) * k11 + (a / L) * k21
        u2 = (one - a / L) * k12 + (a / L) * k22
        L_t = params[i, wp.static(C["L_t"])]
        mL = m_t * L_t
        inv_mL = zero
        if with_absorber != 0:
            inv_mL = one / mL
        mu1 = m_t * u1
        k_t = params[i, wp.static(C["k_t"])]
        k_l = params[i, wp.static(C["k_l"])]
        c_t = params[i, wp.static(C["c_t"])]
        C_p = params[i, wp.static(C["C_p"])]
        ms_g = (params[i, wp.static(C["C_g"])] - C_p) * m_pis

        A = drive[0]
        tan_phi = drive[1]
        F_G = drive[2]
        W_t, F_t = hertz(q[0], v[0], clearance, k_H, c_H0)
        W_b, F_b = hertz(q[1], v[1], clearance, k_H, c_H0)
        if with_absorber == 0:
            f1 = (F_G + M_r * A) * tan_phi + F_t + F_b
            f2 = a * F_t - arm_b * F_b - C_p * F_G + ms_g * A
            return vec3(k11 * f1 + k12 * f2, k21 * f1 + k22 * f2, zero), W_t, W_b
        gamma = q[2]
        sg, cg = trig.sincos(gamma, poly)
        rel = gamma - (q[0] - q[1]) * inv_L
        rel_d = v[2] - (v[0] - v[1]) * inv_L
        M_t = (k_t * rel * rel + k_l) * rel + c_t * rel_d
        f1 = (F_G + M_r * A) * tan_phi + mL * v[2] * v[2] * (cg * tan_phi - sg) + F_t + F_b
        f2 = a * F_t - arm_b * F_b + M_t - C_p * F_G + ms_g * A
        f3 = -mL * A * sg - M_t
        cs = cg + sg * tan_phi
        gamma_dd = (f3 * inv_mL + cg * (u1 * f1 + u2 * f2)) / (L_t * (one - mu1 * cg * cs))
        f1 = f1 + mL * cs * gamma_dd
        return vec3(k11 * f1 + k12 * f2, k21 * f1 + k22 * f2, gamma_dd), W_t, W_b

    return accelerations
