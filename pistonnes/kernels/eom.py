"""Equations of motion of the piston and its pendulum absorber, as Warp functions.

MODEL.md §4. Generalised coordinates q = (e_t, e_b, gamma) [m, m, rad]; the 2-DOF piston
is rows 1-2 with m_t = 0 and no gamma. Everything is built per floating-point type
``real`` (wp.float64 or wp.float32) by :func:`build`.

The 3x3 solve uses the structure of the mass matrix: rows 1-2 of the piston block
[[m11, m12], [m21, m22]] depend on the design only, so their inverse K is computed once
per design; the pendulum column m13 and row 3 are then eliminated by hand:

    gamma_dd = (f3/(m_t L_t) + cos(gamma) (u1 f1 + u2 f2)) / (L_t (1 - m_t u1 cos(gamma) (cos(gamma) + sin(gamma) tan(phi))))
    (e_t_dd, e_b_dd) = K (f1 - m13 gamma_dd, f2)

with (u1, u2) = ((1 - a/L), a/L) K, the pin's row of K.
"""

import math
from types import SimpleNamespace

import warp as wp

from ..layout import P
from .cache import built_once

# sin and cos on [-pi/4, pi/4]: Taylor coefficients in r^2 (degrees 15 and 16 leave a
# truncation error below 1e-16 there: under one float64 ulp)
SIN_COEFFS = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(8))
COS_COEFFS = tuple((-1) ** k / math.factorial(2 * k) for k in range(9))
# pi/2 split for Cody-Waite reduction: HI has 33 significant bits, so k * HI is exact
# for |k| < 2^20 (|x| < 1.6e6 rad); LO carries the rest of pi/2
PIO2_HI = 1.5707963267341256
PIO2_LO = math.pi / 2 - PIO2_HI
# below this |x| [rad], round(x 2/pi) = 0 and the reduction returns x itself
REDUCE_ABOVE = 0.78


@built_once
def build(real):
    vec3 = wp.types.vector(3, real)
    zero = real(0.0)
    one = real(1.0)

    @wp.struct
    class SinCosPoly:
        """The Taylor coefficients of sin and cos (SIN_COEFFS[1:], COS_COEFFS[1:]). They
        reach the kernels as an argument, so that a GPU reads them as operands from its
        constant memory instead of rebuilding each one in registers at every use."""

        s1: real
        s2: real
        s3: real
        s4: real
        s5: real
        s6: real
        s7: real
        c1: real
        c2: real
        c3: real
        c4: real
        c5: real
        c6: real
        c7: real
        c8: real

    @wp.func
    def sincos_kernel(r: real, p: SinCosPoly):
        """(sin r, cos r) for |r| <= pi/4: Taylor polynomials in r^2."""
        r2 = r * r
        sp = p.s7
        sp = sp * r2 + p.s6
        sp = sp * r2 + p.s5
        sp = sp * r2 + p.s4
        sp = sp * r2 + p.s3
        sp = sp * r2 + p.s2
        sp = sp * r2 + p.s1
        sp = sp * r2 * r + r
        cp = p.c8
        cp = cp * r2 + p.c7
        cp = cp * r2 + p.c6
        cp = cp * r2 + p.c5
        cp = cp * r2 + p.c4
        cp = cp * r2 + p.c3
        cp = cp * r2 + p.c2
        cp = cp * r2 + p.c1
        cp = cp * r2 + one
        return sp, cp

    @wp.func
    def sincos(x: real, p: SinCosPoly):
        """(sin x, cos x) with one shared Cody-Waite reduction by pi/2 and polynomials
        on [-pi/4, pi/4]; accurate to about an ulp for |x| < 1.6e6 rad (a pendulum
        angle beyond that has long left the bore). A pendulum angle is nearly always
        inside [-REDUCE_ABOVE, REDUCE_ABOVE], where the reduction is the identity
        (k = 0): that case skips it, with the same result."""
        if wp.abs(x) <= real(wp.static(REDUCE_ABOVE)):
            return sincos_kernel(x, p)
        k = wp.round(x * real(wp.static(2.0 / math.pi)))
        r = (x - k * real(wp.static(PIO2_HI))) - k * real(wp.static(PIO2_LO))
        sp, cp = sincos_kernel(r, p)
        # quadrant q = k mod 4: (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s)
        q = int(k) & 3
        s = sp
        c = cp
        if q == 1:
            s = cp
            c = -sp
        elif q == 2:
            s = -sp
            c = -cp
        elif q == 3:
            s = -cp
            c = sp
        return s, c

    @wp.struct
    class Design:
        """Per-design constants of the equations of motion, SI. Constants that only the
        metrics need stay in the parameter row and are read where they are used."""

        M_r: real  # m_pis + m_pin + m_t [kg]
        inv_L: real  # 1 / skirt length [1/m]
        a: real  # skirt top to pin [m]
        arm_b: real  # pin to skirt bottom, L - a [m]
        clearance: real  # [m]
        k_H: real  # [N/m^1.5]
        c_H0: real  # contact damping c_H = c_H0 delta^(1/4) [N s/m^1.25]
        k11: real  # inverse of the piston block [1/kg, 1/(kg m)]
        k12: real
        k21: real
        k22: real
        u1: real  # pin row of that inverse
        u2: real
        mL: real  # m_t L_t [kg m]
        inv_mL: real  # 1 / (m_t L_t)
        L_t: real  # pendulum length [m]
        mu1: real  # m_t u1 [-]
        k_t: real  # [N m/rad^3]
        k_l: real  # [N m/rad]
        c_t: real  # [N m s/rad]
        C_p: real  # pin offset [m]
        ms_g: real  # (C_g - C_p) m_pis [kg m], for M_s

    @wp.func
    def load_design(params: wp.array2d(dtype=real), i: int, with_absorber: int) -> Design:
        """Constants of design i; with_absorber = 0 drops the pendulum (2-DOF)."""
        d = Design()
        m_pis = params[i, wp.static(P["m_pis"])]
        m_pin = params[i, wp.static(P["m_pin"])]
        I_pis = params[i, wp.static(P["I_pis"])]
        a = params[i, wp.static(P["a"])]
        b = params[i, wp.static(P["b"])]
        L = params[i, wp.static(P["L"])]
        m_t = zero
        if with_absorber != 0:
            m_t = params[i, wp.static(P["mass_ratio"])] * (m_pis + m_pin)
        d.M_r = m_pis + m_pin + m_t
        d.inv_L = one / L
        d.a = a
        d.arm_b = L - a
        d.clearance = params[i, wp.static(P["clearance"])]
        d.k_H = params[i, wp.static(P["k_H"])]
        # MODEL.md §4: c_H(delta) = 2 zeta_H sqrt(1.5 k_H delta^(1/2) m_eq), m_eq = m_pis + m_pin
        d.c_H0 = real(2.0) * params[i, wp.static(P["zeta_H"])] * wp.sqrt(real(1.5) * d.k_H * (m_pis + m_pin))
        # MODEL.md §4 rows 1-2, the piston block
        m11 = m_pis * (one - b / L) + (m_pin + m_t) * (one - a / L)
        m12 = m_pis * b / L + (m_pin + m_t) * a / L
        m21 = I_pis / L + m_pis * (a - b) * (one - b / L)
        m22 = -I_pis / L + m_pis * (a - b) * b / L
        det = m11 * m22 - m12 * m21
        d.k11 = m22 / det
        d.k12 = -m12 / det
        d.k21 = -m21 / det
        d.k22 = m11 / det
        d.u1 = (one - a / L) * d.k11 + (a / L) * d.k21
        d.u2 = (one - a / L) * d.k12 + (a / L) * d.k22
        d.L_t = params[i, wp.static(P["L_t"])]
        d.mL = m_t * d.L_t
        d.inv_mL = zero
        if with_absorber != 0:
            d.inv_mL = one / d.mL
        d.mu1 = m_t * d.u1
        d.k_t = params[i, wp.static(P["k_t"])]
        d.k_l = params[i, wp.static(P["k_l"])]
        d.c_t = params[i, wp.static(P["c_t"])]
        d.C_p = params[i, wp.static(P["C_p"])]
        d.ms_g = (params[i, wp.static(P["C_g"])] - d.C_p) * m_pis
        return d

    @wp.func
    def hertz_load(e: real, e_d: real, d: Design):
        """Load W >= 0 [N] on the wall that skirt end e [m] presses (MODEL.md §4):
        W = max(0, k_H delta^1.5 + c_H(delta) delta_dot), delta = |e| - c. Also the
        lateral force on the piston [N] and the penetration rate delta_dot [m/s]."""
        delta = wp.abs(e) - d.clearance
        W = zero
        F = zero
        delta_d = zero
        if delta > zero:
            side = one
            if e < zero:
                side = -one
            delta_d = side * e_d
            root = wp.sqrt(delta)
            W = wp.max(d.k_H * delta * root + d.c_H0 * wp.sqrt(root) * delta_d, zero)
            F = -side * W
        return W, F, delta_d

    @wp.func
    def accelerations_2dof(q: vec3, v: vec3, drive: vec3, d: Design, p: SinCosPoly):
        """q_dd of the 2-DOF piston. drive = (ydd + g [m/s^2], tan_phi, F_G [N]); p is
        unused (the signature is accelerations_3dof's). Returns (q_dd [m/s^2], W_top [N],
        W_bottom [N], sin(gamma) = 0)."""
        A = drive[0]
        tan_phi = drive[1]
        F_G = drive[2]
        W_t, F_t, dd_t = hertz_load(q[0], v[0], d)
        W_b, F_b, dd_b = hertz_load(q[1], v[1], d)
        f1 = (F_G + d.M_r * A) * tan_phi + F_t + F_b
        f2 = d.a * F_t - d.arm_b * F_b - d.C_p * F_G + d.ms_g * A
        return vec3(d.k11 * f1 + d.k12 * f2, d.k21 * f1 + d.k22 * f2, zero), W_t, W_b, zero

    @wp.func
    def accelerations_3dof(q: vec3, v: vec3, drive: vec3, d: Design, p: SinCosPoly):
        """q_dd of the piston with its pendulum absorber; returns as accelerations_2dof,
        with sin(gamma) for the bore check."""
        A = drive[0]
        tan_phi = drive[1]
        F_G = drive[2]
        W_t, F_t, dd_t = hertz_load(q[0], v[0], d)
        W_b, F_b, dd_b = hertz_load(q[1], v[1], d)
        gamma = q[2]
        sg, cg = sincos(gamma, p)
        rel = gamma - (q[0] - q[1]) * d.inv_L
        rel_d = v[2] - (v[0] - v[1]) * d.inv_L
        # MODEL.md §4: M_t = k_t (gamma - beta)^3 + k_l (gamma - beta) + c_t (gamma_d - beta_d)
        M_t = (d.k_t * rel * rel + d.k_l) * rel + d.c_t * rel_d
        f1 = (F_G + d.M_r * A) * tan_phi + d.mL * v[2] * v[2] * (cg * tan_phi - sg) + F_t + F_b
        f2 = d.a * F_t - d.arm_b * F_b + M_t - d.C_p * F_G + d.ms_g * A
        f3 = -d.mL * A * sg - M_t
        cs = cg + sg * tan_phi
        gamma_dd = (f3 * d.inv_mL + cg * (d.u1 * f1 + d.u2 * f2)) / (d.L_t * (one - d.mu1 * cg * cs))
        f1 = f1 + d.mL * cs * gamma_dd  # f1 - m13 gamma_dd, m13 = -m_t L_t (cos + sin tan_phi)
        return vec3(d.k11 * f1 + d.k12 * f2, d.k21 * f1 + d.k22 * f2, gamma_dd), W_t, W_b, sg

    def sincos_poly() -> SinCosPoly:
        """The coefficients, for a kernel's SinCosPoly argument."""
        p = SinCosPoly()
        for k in range(1, 8):
            setattr(p, f"s{k}", SIN_COEFFS[k])
        for k in range(1, 9):
            setattr(p, f"c{k}", COS_COEFFS[k])
        return p

    return SimpleNamespace(
        vec3=vec3,
        SinCosPoly=SinCosPoly,
        sincos_poly=sincos_poly,
        sincos=sincos,
        sincos_kernel=sincos_kernel,
        Design=Design,
        load_design=load_design,
        hertz_load=hertz_load,
        accelerations_2dof=accelerations_2dof,
        accelerations_3dof=accelerations_3dof,
    )
