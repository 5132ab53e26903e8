"""sin and cos of an absorber angle, as Warp functions: one shared Cody-Waite reduction
by pi/2 and Taylor polynomials on [-pi/4, pi/4], whose coefficients reach the kernels as
an argument (:class:`SinCosPoly`), so that a GPU reads them as operands from its
constant memory instead of rebuilding each one in registers at every use."""

import math
from types import SimpleNamespace

import warp as wp

from pistonnes.kernels.cache import built_once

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
    """SinCosPoly, sincos and sincos_poly for floating-point type ``real``."""
    one = real(1.0)

    @wp.struct
    class SinCosPoly:
        """The Taylor coefficients of sin and cos (SIN_COEFFS[1:], COS_COEFFS[1:])."""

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
        """(sin x, cos x) [rad -> -], accurate to about an ulp for |x| < 1.6e6 rad (a
        pendulum angle beyond that has long left the bore). A pendulum angle is nearly
        always inside [-REDUCE_ABOVE, REDUCE_ABOVE], where the reduction is the identity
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

    def sincos_poly() -> SinCosPoly:
        """The coefficients, for a kernel's SinCosPoly argument."""
        p = SinCosPoly()
        for k in range(1, 8):
            setattr(p, f"s{k}", SIN_COEFFS[k])
        for k in range(1, 9):
            setattr(p, f"c{k}", COS_COEFFS[k])
        return p

    return SimpleNamespace(SinCosPoly=SinCosPoly, sincos=sincos, sincos_kernel=sincos_kernel, sincos_poly=sincos_poly)
