"""The instruction set the CPU kernels are compiled for: a named one, never the host's.

Why: this vibro-impact system is chaotic, so a difference in the last bit of one step
becomes another trajectory within a few engine cycles, and another mean over the
evaluation window. Compiled with ``-march=native`` a kernel used whatever the host
offers (AVX-512 on one machine, AVX2 on another), and the compiler's choices of
instructions, fused multiply-adds included, followed: the same config gave other
numbers, and other verdicts, on another CPU. Compiled for one named instruction set, a
kernel makes the same choices on every host that runs it, and so computes the same bits.

The target is ``x86-64-v3`` (PREFERRED): the x86-64 psABI level with AVX2, FMA, BMI1/2,
F16C, LZCNT and MOVBE, which every x86 CPU since about 2015 (Intel Haswell, AMD
Excavator and Zen) runs, and which keeps the fused multiply-adds that the float64 build
is tuned for (tuning.CPU_FLAGS). A host that cannot run it takes a named fallback and
says so once per process (a CpuTargetWarning): ``x86-64`` (the baseline every x86-64
CPU runs) on an older x86 CPU, ``generic`` (LLVM's baseline CPU of the host's
architecture, e.g. ARMv8-A on arm64) elsewhere. A fallback's bits are its own: right
numbers, but not those of an x86-64-v3 host, so a committed reference (its hash in
tests/data/reference_sweep.sha256) does not apply there. Every dataset records the
target it ran with (solver/kernel_tuning.py: tuning_metadata).

Warp's embedded clang takes the target as a cc1 flag, ``-target-cpu x86-64-v3``; it
refuses the driver's ``-march=x86-64-v3`` ("unknown argument").

Which features the host has: LLVM's own answer through Warp (the host features that
``-march=native`` would use, in LLVM's names, on every operating system, AVX counted
only where the OS saves its registers) once Warp is initialised; before that, on
Linux, the flags of /proc/cpuinfo (the kernel's view: it also clears AVX where it does
not save the registers). Where neither can be read, the host takes the fallback, which
runs on every CPU of its architecture. The choice is made once per process and kept, so
that every kernel of the process and the metadata it writes agree.
"""

from __future__ import annotations

import dataclasses
import platform
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

PREFERRED = "x86-64-v3"
X86_FALLBACK = "x86-64"
OTHER_FALLBACK = "generic"
# what LLVM's x86-64-v3 asks of the CPU, in LLVM's feature names: the x86-64 baseline,
# x86-64-v2's additions and v3's (llvm/lib/Target/X86/X86.td, ProcessorFeatures)
X86_64_V3_FEATURES = (
    "cmov", "cx8", "fxsr", "mmx", "sse", "sse2",
    "cx16", "sahf", "popcnt", "crc32", "sse3", "ssse3", "sse4.1", "sse4.2",
    "avx", "avx2", "bmi", "bmi2", "f16c", "fma", "lzcnt", "movbe", "xsave",
)  # fmt: skip
# the same features as /proc/cpuinfo names them on Linux (crc32 comes with SSE4.2 there)
CPUINFO_NAMES = {
    "sahf": "lahf_lm",
    "crc32": "sse4_2",
    "sse3": "pni",
    "sse4.1": "sse4_1",
    "sse4.2": "sse4_2",
    "bmi": "bmi1",
    "lzcnt": "abm",
}
X86_MACHINES = ("x86_64", "amd64", "x64")


class CpuTargetWarning(UserWarning):
    """The host cannot run the preferred instruction set: its CPU kernels compile for a
    fallback, whose results differ in the last bits from a preferred host's."""


@dataclass(frozen=True)
class CpuTarget:
    """The instruction set of this process's CPU kernels.

    name: LLVM's name of the target CPU (``-target-cpu``): PREFERRED or a fallback.
    fallback: True where the host cannot run PREFERRED.
    reason: why a fallback was taken (the missing features); '' for PREFERRED.
    features_from: where the host's features were read: 'llvm' (Warp's LLVM),
        '/proc/cpuinfo', or 'none' where neither could be read.
    """

    name: str
    fallback: bool
    reason: str
    features_from: str

    @property
    def flag(self) -> str:
        """The compiler flag naming the target (a cc1 flag of Warp's clang)."""
        return f"-target-cpu {self.name}"

    def metadata(self) -> dict:
        """What a dataset records of it."""
        return dataclasses.asdict(self)


def choose(machine: str, features: frozenset[str] | None, features_from: str = "none") -> CpuTarget:
    """The target for a host of architecture ``machine`` (platform.machine()) with CPU
    ``features`` in LLVM's names (None: unknown)."""
    if machine.lower() not in X86_MACHINES:
        return CpuTarget(OTHER_FALLBACK, True, f"not an x86-64 CPU ({machine})", features_from)
    if features is None:
        return CpuTarget(X86_FALLBACK, True, "the CPU's features could not be read", features_from)
    missing = [f for f in X86_64_V3_FEATURES if f not in features]
    if missing:
        return CpuTarget(X86_FALLBACK, True, f"the CPU lacks {', '.join(missing)}", features_from)
    return CpuTarget(PREFERRED, False, "", features_from)


def baseline(machine: str | None = None) -> str:
    """The named baseline of the architecture (X86_FALLBACK or OTHER_FALLBACK), which
    needs no look at the CPU: for the kernels without floating-point arithmetic, whose
    bits no instruction set changes, built at import, before Warp can be asked
    (kernels/active_list.py)."""
    machine = platform.machine() if machine is None else machine
    return X86_FALLBACK if machine.lower() in X86_MACHINES else OTHER_FALLBACK


def host_features() -> tuple[frozenset[str] | None, str]:
    """The host CPU's features in LLVM's names, and where they were read (see the module
    docstring); (None, 'none') where they could not be."""
    features = _llvm_features()
    if features is not None:
        return features, "llvm"
    features = _cpuinfo_features()
    if features is not None:
        return features, "/proc/cpuinfo"
    return None, "none"


def cpu_target() -> CpuTarget:
    """The target of this process's CPU kernels, chosen at the first call and kept; the
    first call that chooses a fallback warns (CpuTargetWarning), once per process."""
    global _chosen
    with _lock:
        if _chosen is None:
            features, source = host_features()
            _chosen = choose(platform.machine(), features, source)
            if _chosen.fallback:
                warnings.warn(
                    f"pistonnes: CPU kernels compile for {_chosen.name}, not {PREFERRED}: {_chosen.reason}. "
                    f"Their results are right but differ in the last bits from an {PREFERRED} host's, and in this "
                    "chaotic system so do trajectories and means; the dataset records the target",
                    CpuTargetWarning,
                    stacklevel=2,
                )
        return _chosen


_chosen: CpuTarget | None = None
_lock = threading.Lock()


def _llvm_features() -> frozenset[str] | None:
    """Warp's LLVM host features (a private function of Warp 1.19), once Warp's runtime
    is loaded; None before, or where Warp no longer has it."""
    try:
        from warp._src import context
    except ImportError:  # pragma: no cover - another Warp
        return None
    if getattr(context, "runtime", None) is None or not hasattr(context, "_get_cpu_feature_set"):
        return None
    try:
        return frozenset(context._get_cpu_feature_set()) or None
    except Exception:  # pragma: no cover - a private API that changed
        return None


def _cpuinfo_features(path: Path = Path("/proc/cpuinfo")) -> frozenset[str] | None:
    """The first CPU's flags of /proc/cpuinfo translated to LLVM's names, for the
    features that X86_64_V3_FEATURES asks for; None where the file has no flags line."""
    try:
        text = path.read_text()
    except OSError:
        return None
    for line in text.splitlines():
        key, sep, value = line.partition(":")
        if sep and key.strip() == "flags":
            flags = set(value.split())
            return frozenset(f for f in X86_64_V3_FEATURES if CPUINFO_NAMES.get(f, f) in flags)
    return None
