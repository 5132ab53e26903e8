"""The committed reference sweep's numbers, bit for bit: the CPU kernels compile for a
named instruction set (x86-64-v3, kernels/cpu_target.py), so every host that has it
computes the same bits, and the SHA-256 of the reference sweep's designs and baselines
(tests/data/reference_sweep.toml, the digest of tests/reference_sweep.py) is the one
in tests/data/reference_sweep.sha256, in float64 and float32.

A changed digest means a changed result: the code, Warp (its LLVM) or a dependency now
computes other numbers for the same config. Where that is meant, regenerate the digests
with ``python tests/reference_sweep.py --write`` (PYTHONPATH at this checkout) and say
why in the commit; where it is not, it is a bug. A host that compiles for a fallback
target (no AVX2/FMA, or not x86-64) skips: its bits are legitimately other. The drive
tables, computed on the host, do not depend on numpy's SIMD path either
(drive/exact_math.py, tests/test_exact_math.py; docs/model.md, "Precision").
"""

import pytest

from pistonnes.kernels.cpu_target import PREFERRED, cpu_target
from pistonnes.solver.devices import init_warp

from .reference_sweep import committed, digest, run


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_the_reference_sweep_gives_the_committed_bits(tmp_path, precision):
    init_warp("cpu")  # before the target is chosen: LLVM's reading of the CPU, on any OS
    target = cpu_target()
    if target.fallback:
        pytest.skip(f"this host compiles CPU kernels for {target.name}, not {PREFERRED} ({target.reason}): other bits")
    got = digest(run(precision, tmp_path / precision))
    want = committed()[precision]
    assert got == want, (
        f"the reference sweep's {precision} numbers changed (SHA-256 {got}, committed {want}): a changed "
        "hash means a changed result. If the change is meant, regenerate with "
        "`python tests/reference_sweep.py --write` and say why in the commit; otherwise it is a bug"
    )
