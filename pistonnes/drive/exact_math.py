"""sin, cos, exp and powers of float64 arrays from +, -, *, / alone, so that the drive
tables have the same bits on every host.

Why: the motion is chaotic, so a last-bit difference in one drive table becomes another
trajectory (docs/model.md, "Precision"). numpy's float64 transcendental functions pick
their implementation by CPU feature at run time: with AVX-512 (``X86_V4``) ``np.exp``,
``np.log``, ``np.power`` (any exponent but numpy's fast cases 2, 0.5, -1, 0, 1),
``np.tan``, ``np.arcsin``... are its own SIMD code, without it they are the C library's,
and the two round differently (measured: ``NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"``
moved 5 % of ``np.exp``'s results by an ulp, and the Wiebe heat release and
``cos(phi)**3`` of the drive with them). ``np.sin``/``np.cos`` are the C library's on
every path today, which ties them to its version and its own CPU dispatch (glibc has FMA
variants) and to the OS.

Here each function is a range reduction and a polynomial written with numpy's add,
subtract, multiply, divide, rint and integer bit operations, which IEEE 754 rounds
correctly (the same bits with SSE, AVX2 or AVX-512, in any C library; numpy never fuses
a * b + c across ufuncs). Their results are within a few ulps of the true values (against
``math``: exp 1, log 3, sin and cos 2 ulps of max(|value|, 1e-3)), not bit-equal to any
library's. sin and cos are the kernels' Taylor polynomials
(pistonnes/kernels/trig.py) after a finer reduction, without fused multiply-adds.
"""

from __future__ import annotations

import math

import numpy as np

# pi/2 in three parts for Cody-Waite reduction (fdlibm's): PIO2_1 and PIO2_2 have 33
# significant bits, so k * PIO2_1 and k * PIO2_2 are exact for |k| < 2^20 (|x| < 1.6e6 rad),
# and the sum is pi/2 within 1e-37, so that a crank angle of many cycles reduces to an ulp
# (kernels/trig.py's two parts leave k 6e-17 there: enough for a pendulum's angle)
PIO2_1 = 1.57079632673412561417e00
PIO2_2 = 6.07710050630396597660e-11
PIO2_2T = 2.02226624879595063154e-21
SINCOS_LIMIT = 2.0**20 * PIO2_1
# Taylor coefficients in r^2 on [-pi/4, pi/4]; degrees 15 and 16 truncate below 1e-16
SIN_COEFFS = tuple((-1) ** k / math.factorial(2 * k + 1) for k in range(8))
COS_COEFFS = tuple((-1) ** k / math.factorial(2 * k) for k in range(9))

# ln 2 in two parts (fdlibm's): HI has 32 significant bits, so k * HI is exact for |k| < 2^21
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
# exp(r) on |r| <= ln2 / 2: Taylor to degree 13 (the next term is below 5e-18)
EXP_COEFFS = tuple(1.0 / math.factorial(n) for n in range(14))
EXP_CLIP = 800.0  # exp(-800) is 0 and exp(800) is inf, as for any |x| beyond
# log(m) = 2 atanh(s), s = (m - 1)/(m + 1), |s| <= 0.172 for m in [sqrt(1/2), sqrt(2)):
# 2 s sum s^2j / (2j + 1), j <= 10 (the next term is below 3e-17 relative)
ATANH_COEFFS = tuple(1.0 / (2 * j + 1) for j in range(11))
SQRT2 = math.sqrt(2.0)  # correctly rounded, as every sqrt
INTEGER_POWERS = 64  # exponents 0..64 that are integers: repeated multiplication

_MANTISSA = np.int64((1 << 52) - 1)
_EXPONENT_ONE = np.int64(1023 << 52)


def _horner(coeffs, z):
    p = np.full_like(z, coeffs[-1])
    for c in coeffs[-2::-1]:
        p = p * z + c
    return p


def _pow2(k: np.ndarray) -> np.ndarray:
    """2.0**k for integers -1022 <= k <= 1023, from its bits."""
    return ((k + 1023) << 52).view(np.float64)


def sincos(x) -> tuple[np.ndarray, np.ndarray]:
    """(sin x, cos x) [rad -> -] for |x| < 1.6e6 rad, within 2e-16."""
    x = np.asarray(x, dtype=np.float64)
    too_big = np.abs(x) >= SINCOS_LIMIT  # not a NaN: that comes out NaN
    if np.any(too_big):
        raise ValueError(f"sincos: |x| up to {np.max(np.abs(x[too_big])):g} rad; expected below {SINCOS_LIMIT:g} rad")
    k = np.rint(x * (2.0 / math.pi))
    r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_2T
    r2 = r * r
    s = _horner(SIN_COEFFS[1:], r2) * r2 * r + r
    c = _horner(COS_COEFFS, r2)
    # quadrant q = k mod 4 (exact in floats): (sin, cos) = (s, c), (c, -s), (-s, -c), (-c, s)
    q = k - 4.0 * np.floor(0.25 * k)
    sin_x = np.where(q == 0, s, np.where(q == 1, c, np.where(q == 2, -s, -c)))
    cos_x = np.where(q == 0, c, np.where(q == 1, -s, np.where(q == 2, -c, s)))
    return sin_x, cos_x


def sin(x) -> np.ndarray:
    return sincos(x)[0]


def cos(x) -> np.ndarray:
    return sincos(x)[1]


def exp(x) -> np.ndarray:
    """e^x within an ulp (0 below -745.2, inf above 709.8)."""
    x = np.asarray(x, dtype=np.float64)
    nan = np.isnan(x)  # computed as 0 (k must be an integer), and NaN again at the end
    xc = np.clip(np.where(nan, 0.0, x), -EXP_CLIP, EXP_CLIP)
    k = np.rint(xc * (1.0 / math.log(2.0)))
    r = (xc - k * LN2_HI) - k * LN2_LO
    p = _horner(EXP_COEFFS, r)
    # scale by 2^k in two exact halves, so that an underflow rounds once, at the end
    ki = k.astype(np.int64)
    half = ki >> 1
    with np.errstate(over="ignore"):
        out = p * _pow2(half) * _pow2(ki - half)
    return np.where(nan, np.nan, out)


def log(x) -> np.ndarray:
    """Natural log within 3 ulps, for x >= 0 (log 0 = -inf; negative x: nan)."""
    x = np.asarray(x, dtype=np.float64)
    tiny = x < 2.0**-1022  # subnormals: scale into the normal range first
    xs = x * np.where(tiny, 2.0**54, 1.0)
    bits = np.where(xs > 0, xs, 1.0).view(np.int64)
    e = (bits >> 52) - 1023 - np.where(tiny, 54, 0)
    m = ((bits & _MANTISSA) | _EXPONENT_ONE).view(np.float64)  # in [1, 2)
    big = m > SQRT2
    m = np.where(big, 0.5 * m, m)
    e = (e + big).astype(np.float64)
    s = (m - 1.0) / (m + 1.0)
    log_m = 2.0 * s * _horner(ATANH_COEFFS, s * s)
    out = e * LN2_HI + (e * LN2_LO + log_m)
    out = np.where(x == 0, -np.inf, out)
    out = np.where(x == np.inf, np.inf, out)
    return np.where((x < 0) | np.isnan(x), np.nan, out)


def power(x, a: float) -> np.ndarray:
    """x^a for x >= 0 and a scalar a: an integer 0 <= a <= 64 by repeated squaring (as
    numpy's own x**2; an ulp for a = 3), any other a as exp(a log x) (its error grows with
    |a log x|: 18 ulps for a = 2.5 on [0, 3])."""
    x = np.asarray(x, dtype=np.float64)
    a = float(a)
    if a.is_integer() and 0 <= a <= INTEGER_POWERS:
        n, out, square = int(a), np.ones_like(x), x
        while n:
            if n & 1:
                out = out * square
            n >>= 1
            if n:
                square = square * square
        return out
    with np.errstate(invalid="ignore", over="ignore"):
        out = exp(a * log(x))
    # 0^a: 0 for a > 0, inf for a < 0 (a * log 0 is -inf or +inf, exp gives that already)
    return np.where(x == 0, 0.0 if a > 0 else np.inf, out)
