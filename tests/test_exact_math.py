"""pistonnes.drive.exact_math: sin, cos, exp, log and powers from +, -, *, / only (the same
bits on any host), accurate to a few ulps."""

import math

import numpy as np
import pytest

from pistonnes.drive import exact_math as em


def _ulps(got, want) -> float:
    want = np.asarray(want, dtype=np.float64)
    return float(np.max(np.abs(got - want) / np.spacing(np.abs(want))))


def test_exact_math_is_within_a_few_ulps_of_the_c_library():
    """exp within 1 ulp, log 3, sin and cos 2e-16 over crank angles of many cycles, integer
    powers as repeated products and others as exp(a log x); edge values as IEEE's."""
    rng = np.random.default_rng(7)
    x = np.concatenate(
        [rng.uniform(-700.0, 700.0, 20000), rng.uniform(-1.0, 1.0, 20000), rng.uniform(-745.0, -708.0, 2000)]
    )
    assert _ulps(em.exp(x), [math.exp(v) for v in x]) <= 1
    y = np.concatenate([np.exp(rng.uniform(-700.0, 700.0, 20000)), rng.uniform(0.5, 2.0, 20000), [5e-324, 1e-310]])
    assert _ulps(em.log(y), [math.log(v) for v in y]) <= 3
    t = np.concatenate(
        [rng.uniform(-2000.0, 2000.0, 40000), rng.uniform(-1.0, 1.0, 20000), np.arange(-64, 65) * math.pi / 4]
    )
    s, c = em.sincos(t)
    assert np.max(np.abs(s - [math.sin(v) for v in t])) <= 2.3e-16
    assert np.max(np.abs(c - [math.cos(v) for v in t])) <= 2.3e-16
    z = rng.uniform(0.0, 3.0, 20000)
    assert np.array_equal(em.power(z, 2.0), z * z) and np.array_equal(em.power(z, 3.0), z * z * z)
    assert _ulps(em.power(z, 2.5), [math.pow(v, 2.5) for v in z]) <= 32
    np.testing.assert_array_equal(
        em.exp(np.array([np.nan, np.inf, -np.inf, 710.0, -746.0, 0.0])), [np.nan, np.inf, 0, np.inf, 0, 1]
    )
    np.testing.assert_array_equal(em.log(np.array([0.0, -1.0, np.inf, 1.0])), [-np.inf, np.nan, np.inf, 0.0])
    np.testing.assert_array_equal(em.power(np.array([0.0, 1.0]), 0.0), [1.0, 1.0])
    np.testing.assert_array_equal(em.power(np.array([0.0, 1.0]), 1.7), [0.0, 1.0])
    with pytest.raises(ValueError, match="sincos"):
        em.sincos(np.array([2e6]))
