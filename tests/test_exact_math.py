"""The drive tables have the same bits whichever SIMD path numpy takes: their sin, cos,
exp and powers come from pistonnes.drive.exact_math (+, -, *, / only), which is accurate
to a few ulps; numpy's own float64 exp and power would round differently with AVX-512
than without (docs/model.md, "Precision")."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pistonnes.drive import exact_math as em

ROOT = Path(__file__).resolve().parents[1]
# numpy's names of the AVX-512 dispatch targets: without them it takes its AVX2 (x86-64-v3) paths
AVX512 = ("X86_V4", "AVX512_ICL")

DRIVES = """
import hashlib, numpy as np
from pistonnes.config import Config
from pistonnes.drive.tables import OperatingPoint, build_drive

def drive_digest():
    h = hashlib.sha256()
    base = Config()
    harmonic = {"speed.model": "harmonic", "speed.orders": [2, 4, 6], "speed.amplitudes": [0.03, 0.01, 0.004], "speed.phases_deg": [10.0, -35.0, 80.0]}
    for changes in ({}, {"speed.speed_rpm": 4000.0, "pressure.wiebe_m": 1.7}, harmonic, {"speed.model": "constant"}):
        cfg = base.replace(**changes)
        d = build_drive(OperatingPoint.from_config(cfg), cfg.solver.dt, cfg.solver.max_cycles)
        for a in (d.t, d.theta, d.omega, d.alpha, d.ydd, d.tan_phi, d.p, d.F_G, d.cycle_start, np.array(d.period)):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()
"""


def _numpy_features() -> dict:
    from numpy._core._multiarray_umath import __cpu_features__

    return __cpu_features__


def _ulps(got, want) -> float:
    want = np.asarray(want, dtype=np.float64)
    return float(np.max(np.abs(got - want) / np.spacing(np.abs(want))))


def test_exact_math_is_within_a_few_ulps_of_the_c_library():
    """exp within 1 ulp, log 3, sin and cos 2e-16 over crank angles of many cycles, integer
    powers as repeated products and others as exp(a log x); edge values as IEEE's, NaN
    as NaN."""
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
    nan = np.array([np.nan])  # a NaN stays NaN (tests/test_reliability.py's rule)
    assert all(
        np.isnan(v).all() for v in (*em.sincos(nan), em.exp(nan), em.log(nan), em.power(nan, 2.5), em.power(nan, 3.0))
    )
    with pytest.raises(ValueError, match="sincos"):
        em.sincos(np.array([2e6]))


@pytest.mark.skipif(
    not all(_numpy_features().get(f) for f in AVX512),
    reason="numpy takes no AVX-512 path on this CPU, so there is no other path to compare with here",
)
def test_the_drive_tables_have_the_same_bits_without_numpys_avx512_paths():
    """The drives of four operating points (flywheel, another speed and Wiebe exponent,
    harmonic, constant speed) built in a process whose numpy may not use AVX-512 (as on an
    AVX2-only host of the x86-64-v3 set) hash as in this one, which uses it. Before
    exact_math, numpy's exp and power made them differ."""
    namespace = {}
    exec(DRIVES, namespace)
    here = namespace["drive_digest"]()
    check = "from numpy._core._multiarray_umath import __cpu_features__ as f\n"
    check += f"assert not any(f[n] for n in {AVX512!r}), 'numpy still uses AVX-512'\n"
    env = {
        **os.environ,
        "NPY_DISABLE_CPU_FEATURES": " ".join(AVX512),
        "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
    }
    done = subprocess.run(
        [sys.executable, "-c", check + DRIVES + "print(drive_digest())"],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=ROOT,
        env=env,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.strip() == here, "the drive tables' bits depend on numpy's SIMD path"
