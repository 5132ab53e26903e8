"""The CPU kernels compile for a named instruction set, x86-64-v3, never the host's
(-march=native), so that their bits do not depend on the host CPU; a host that cannot
run it takes a named fallback and says so once; every CPU dataset records the target."""

import platform
import subprocess
import sys
from pathlib import Path

import pytest

from pistonnes.kernels import Tuning
from pistonnes.kernels import cpu_target as ct
from pistonnes.solver.kernel_tuning import tuning_metadata

ROOT = Path(__file__).resolve().parents[1]
V3 = frozenset(ct.X86_64_V3_FEATURES) | {"avx512f", "64bit"}


def test_the_target_is_x86_64_v3_where_the_cpu_has_its_features_and_a_named_fallback_elsewhere():
    assert ct.choose("x86_64", V3, "llvm") == ct.CpuTarget("x86-64-v3", False, "", "llvm")
    assert ct.choose("AMD64", V3).name == "x86-64-v3"  # Windows' name of the architecture
    older = ct.choose("x86_64", V3 - {"fma", "avx2"})  # an x86 CPU before Haswell
    assert (older.name, older.fallback) == ("x86-64", True) and "avx2, fma" in older.reason
    unknown = ct.choose("x86_64", None)
    assert (unknown.name, unknown.fallback) == ("x86-64", True) and "could not be read" in unknown.reason
    for machine in ("arm64", "aarch64"):  # a Mac, a Linux ARM server: LLVM's generic CPU of the architecture
        assert ct.choose(machine, V3).name == "generic" and ct.choose(machine, V3).fallback
    assert ct.baseline("x86_64") == "x86-64" and ct.baseline("arm64") == "generic"


def test_no_kernel_is_built_for_the_host_cpu():
    """Every CPU kernel pistonnes builds names its target: the time loop of each precision,
    the per-cycle statistics and the probe for this process's target, the integer-only
    list compaction for the architecture's baseline."""
    import warp as wp

    from pistonnes.kernels import active_list, series
    from pistonnes.kernels.probe import acceleration_kernel
    from pistonnes.model.layout import ONE_PENDULUM

    target = ct.cpu_target().flag
    flags = [Tuning().kernel_options(p)["module_options"]["cpu_compiler_flags"] for p in ("float64", "float32")]
    assert "-ffp-contract=fast" in flags[0] and "-ffp-contract=fast" not in flags[1]
    modules = [acceleration_kernel(wp.float64, ONE_PENDULUM).module]
    modules += [k.module for k in series.build(wp.float64, ONE_PENDULUM)]
    flags += [m.options["cpu_compiler_flags"] for m in modules]
    assert all(f.startswith(target + " ") for f in flags), flags
    baseline = [k.module.options["cpu_compiler_flags"] for k in active_list.KERNELS]
    assert all(f.startswith(f"-target-cpu {ct.baseline()} ") for f in baseline), baseline
    assert not any("-march" in f for f in flags + baseline)


@pytest.mark.skipif(
    platform.machine().lower() not in ct.X86_MACHINES or not Path("/proc/cpuinfo").exists(),
    reason="needs an x86-64 Linux host: both ways of reading the CPU's features",
)
def test_llvm_and_proc_cpuinfo_agree_on_the_target():
    """The target must not depend on whether Warp was initialised when it was chosen:
    LLVM's features (after wp.init) and /proc/cpuinfo's (before) give the same one."""
    from pistonnes.solver.devices import init_warp

    init_warp("cpu")
    llvm = ct._llvm_features()
    cpuinfo = ct._cpuinfo_features()
    assert llvm is not None and cpuinfo is not None
    assert ct.choose("x86_64", llvm) == ct.choose("x86_64", cpuinfo)
    assert {f for f in ct.X86_64_V3_FEATURES if f in llvm} == set(cpuinfo)


def test_a_cpu_dataset_records_its_target_and_a_cuda_one_none():
    cpu = tuning_metadata(Tuning(), False)
    assert cpu["cpu_target"] == ct.cpu_target().metadata()
    assert set(cpu["cpu_target"]) == {"name", "fallback", "reason", "features_from"}
    assert "cpu_target" not in tuning_metadata(Tuning(), True)


FALLBACK_HOST = r"""
import warnings
import numpy as np
from pistonnes.kernels import cpu_target as ct
ct.host_features = lambda: (frozenset(ct.X86_64_V3_FEATURES) - {"fma"}, "llvm")  # an x86 CPU without FMA
from pistonnes.kernels import Tuning
from pistonnes.model.layout import MEAN, ONE_PENDULUM, stat_column
from pistonnes.solver.kernel_tuning import tuning_metadata
from pistonnes.solver.runner import Batch, integrate
from tests.helpers import engine_drive, params_array, params_dict, solver
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    meta = tuning_metadata(Tuning(), False)["cpu_target"]
    flags = Tuning().kernel_options("float64")["module_options"]["cpu_compiler_flags"]
    r = integrate(Batch(params_array(params_dict()), np.zeros(1, dtype=np.int64), (engine_drive(n_cycles=1),)),
                  solver(warmup_cycles=0, eval_cycles=1), ONE_PENDULUM, "cpu")
said = [w for w in caught if issubclass(w.category, ct.CpuTargetWarning)]
assert len(said) == 1, [str(w.message) for w in caught]
assert "x86-64" in str(said[0].message) and "fma" in str(said[0].message)
assert meta == {"name": "x86-64", "fallback": True, "reason": "the CPU lacks fma", "features_from": "llvm"}, meta
assert flags.startswith("-target-cpu x86-64 ") and "march" not in flags, flags
assert r.flags[0] == 0 and r.stats[0, stat_column("contacts_top", MEAN)] > 0, r.stats
print("ok")
"""


@pytest.mark.skipif(platform.machine().lower() not in ct.X86_MACHINES, reason="simulates an older x86-64 CPU")
def test_a_host_without_x86_64_v3_takes_the_baseline_says_so_once_and_its_kernels_run():
    """On a CPU without FMA (simulated: its features read without fma) the kernels
    compile for x86-64, run, the dataset records the fallback and why, and the process
    warns once however many kernels and datasets it makes. In a fresh process: the
    target is chosen once per process."""
    done = subprocess.run([sys.executable, "-c", FALLBACK_HOST], capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-3000:]
