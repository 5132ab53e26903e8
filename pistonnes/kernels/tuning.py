"""How the integrator kernel is built and launched: speed, never results.

Every field of :class:`Tuning` changes how fast a batch runs and nothing it computes:
a dataset is bit-identical whatever the tuning (tests/test_tuning.py), for one pendulum
or several (tests/test_model_slot.py). On the CPU that holds because the float64 build
fuses each a * b + c as its own expression has it, whatever the code around it
(CPU_FLAGS). The CPU build's instruction set is not a tuning either: it is a named one,
x86-64-v3, on every host that has it (kernels/cpu_target.py), so that the bits do not
depend on the host's CPU, and every dataset records it. What changes computed numbers (the predictor's order, the tolerances) is a
``[solver]`` key of the config instead, hashed with it and recorded in every dataset.

Nothing here reads the environment: benchmarks build a Tuning from a spec string
(``Tuning.from_spec``), and the command line passes the one that ``PISTONNES_TUNING``
names, recorded in the dataset's metadata.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, replace

from pistonnes.kernels.cpu_target import cpu_target

ACCEPTS = ("branch", "select")
# what a Tuning left None is on each kind of device (Tuning.for_device). The CUDA values
# were the fastest measured on an H100 (benchmarks/RESULTS.md, fifth session); on the CPU
# the select acceptance ran 15 % slower than the branch, and slices and streams buy nothing
DEVICE_DEFAULTS = {
    "cpu": dict(accept="branch", slices=1, streams=1, in_flight=0),
    "cuda": dict(accept="select", slices=8, streams=3),
}
# designs in flight on a GPU (Tuning.in_flight None): this many waves of the designs its
# SMs hold at once (launch_plan.designs_a_wave)
IN_FLIGHT_WAVES = 2
# The CPU kernels' compiler flags, besides the instruction set (kernels/cpu_target.py:
# x86-64-v3, named, never the host's -march=native, so that every host that runs it
# computes the same bits). WARP_CPU_FLAGS are Warp 1.19's default flags
# (warp.config.cpu_compiler_flags) without their -march=native, spelled out so that a
# Warp release with other defaults does not move a rounding here. float64 adds
# floating-point contraction: a * b + c becomes one fused multiply-add, as nvcc does on
# the GPU by default (fewer instructions, shorter chains). float32 has none: with
# contraction its test designs (tests/test_precision.py) took other rounding paths and
# 3 of 12 met stalled contact onsets that ran out of iterations. float64 leaves out SLP
# vectorization (-fno-slp-vectorize): which of a block's a * b + c it packs into vector
# operations, and so leaves unfused, follows the shape of the code around them, so that
# with it the "branch" acceptance's metrics taken by an if rounded otherwise than by
# selects; without it each multiply-add fuses as its own expression has it, and the CPU
# kernel's speed moved by less than the noise (benchmarks/RESULTS.md, ninth session).
# The flags decide rounding, so they are fixed per precision, not a tuning.
WARP_CPU_FLAGS = (
    "-mllvm=-inline-threshold=9000 -mllvm=-inline-cold-callsite-threshold=3000 -mllvm=-slp-recursion-max-depth=4"
)
CPU_FLAGS = {
    "float64": WARP_CPU_FLAGS + " -ffp-contract=fast -fno-slp-vectorize",
    "float32": WARP_CPU_FLAGS,
}


def cpu_compiler_flags(precision: str | None = None) -> str:
    """Warp's ``cpu_compiler_flags`` of a kernel: the target of this process
    (cpu_target.cpu_target()) and CPU_FLAGS of ``precision`` ('float64', 'float32');
    None: WARP_CPU_FLAGS, for the kernels of neither precision's time loop (the probe
    of accelerations, the per-cycle statistics)."""
    flags = WARP_CPU_FLAGS if precision is None else CPU_FLAGS[precision]
    return f"{cpu_target().flag} {flags}"


@dataclass(frozen=True)
class Tuning:
    """How the kernel is built and launched (speed only).

    block_dim: CUDA threads per block, fixed at compile time (launch bounds). Small
        blocks let a register saving become resident warps (at 200 registers a thread,
        one block of 256 fills an H100 SM's share; blocks of 64 fill it in steps of 2 warps).
    max_registers: CUDA register cap per thread (None: the compiler's choice).
    min_blocks: CUDA blocks per SM that the launch bounds ask for, instead of a cap;
        with smem_spilling, the registers that no longer fit spill to shared memory.
        The default, 6 blocks of 64 (168 registers, 12 warps an SM, the rest spilled
        to shared memory), was the fastest measured (benchmarks/RESULTS.md).
    smem_spilling: let ptxas spill registers to shared memory rather than local memory.
    accept: how a pass takes a converged step: "branch", only the lanes that accept run
        the state update and the metrics (a warp whose lanes accept at different passes
        runs both paths, with their register shuffles); "select", every lane computes
        the candidate update and keeps it or not by selects (one straight path). Both
        compute the same values, bit for bit, for any number of pendulums
        (tests/test_tuning.py, tests/test_model_slot.py). On an H100 "select"
        is 8 % faster with the quartic predictor; on a CPU core 15 % slower
        (DEVICE_DEFAULTS). None: the device's default.
    slices, streams: the launch plan, not the kernel. A GPU runs as many designs at once
        as its SMs hold (12 warps an SM: 50,688 designs on 132 SMs), each for a whole
        launch; a batch of 5.2 such waves takes 6 waves' time. Cut into ``slices``
        launches per engine cycle (the cycle's metrics so far cross in the carry) and
        split over ``streams`` CUDA streams, the next slice of one part fills the SMs that
        the last wave of another leaves idle. On an H100 at 262,144 designs: 2.15e10
        system-steps/s in one launch a cycle, 2.39e10 in 8 slices over 3 streams. None:
        the device's default.
    in_flight: designs a batch integrates at once (solver/launch_plan.py, "conveyor"):
        0, all of them from the first cycle; n > 0, the n that need the most cycles first
        (by their least warm-up), each finished design's slot going to the next waiting
        one, so that a batch's last cycles do not run a few long designs on an emptying
        GPU. None: the device's default (all on the CPU, where a thread runs its designs
        one after another anyway; IN_FLIGHT_WAVES waves of what a GPU's SMs hold).
    """

    block_dim: int = 64
    max_registers: int | None = None
    min_blocks: int | None = 6
    smem_spilling: bool = True
    accept: str | None = None
    slices: int | None = None
    streams: int | None = None
    in_flight: int | None = None

    def __post_init__(self):
        if self.accept is not None and self.accept not in ACCEPTS:
            raise ValueError(f"kernel tuning accept={self.accept!r}: expected one of {', '.join(ACCEPTS)}")
        for key in ("block_dim", "max_registers", "min_blocks", "slices", "streams", "in_flight"):
            value, least = getattr(self, key), 0 if key == "in_flight" else 1
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < least):
                raise ValueError(f"kernel tuning {key}={value!r}: expected an integer >= {least}")

    @classmethod
    def from_spec(cls, spec: str) -> Tuning:
        """'accept=select,slices=4,streams=2' (benchmarks, PISTONNES_TUNING); '' is the default."""
        fields = {}
        names = [f.name for f in dataclasses.fields(cls)]
        for item in filter(None, (x.strip() for x in spec.split(","))):
            key, sep, value = item.partition("=")
            if not sep or key not in names:
                raise ValueError(f"kernel tuning {item!r}: expected key=value with key one of {', '.join(names)}")
            if key == "accept":
                if value not in ACCEPTS:
                    raise ValueError(f"kernel tuning {item!r}: expected accept one of {', '.join(ACCEPTS)}")
                fields[key] = value
            elif key == "smem_spilling":
                if value.lower() not in ("1", "true", "0", "false"):
                    raise ValueError(f"kernel tuning {item!r}: expected smem_spilling true or false")
                fields[key] = value.lower() in ("1", "true")
            else:
                try:
                    fields[key] = None if value.lower() == "none" else int(value)
                except ValueError:
                    raise ValueError(f"kernel tuning {item!r}: expected an integer or none") from None
        return cls(**fields)

    def spec(self) -> str:
        """The fields that differ from the default, as from_spec reads them ('' for the default)."""
        default = Tuning()
        items = []
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value != getattr(default, f.name):
                items.append(f"{f.name}={str(value).lower() if isinstance(value, bool) else value}")
        return ",".join(items)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def for_device(self, device_is_cuda: bool) -> Tuning:
        """This tuning with the fields it left None taken from DEVICE_DEFAULTS for a CUDA
        device or the CPU (where streams are always 1)."""
        defaults = DEVICE_DEFAULTS["cuda" if device_is_cuda else "cpu"]
        chosen = {key: value if getattr(self, key) is None else getattr(self, key) for key, value in defaults.items()}
        if not device_is_cuda:
            chosen["streams"] = 1
        return replace(self, **chosen)

    def kernel(self) -> Tuning:
        """This tuning without its launch plan: what the kernel's build depends on."""
        return replace(self, slices=None, streams=None, in_flight=None)

    def kernel_options(self, precision: str) -> dict:
        """Options of ``wp.kernel`` for this tuning and a precision ('float64', 'float32')."""
        module_options = {"block_dim": self.block_dim, "cpu_compiler_flags": cpu_compiler_flags(precision)}
        options = dict(module_options=module_options, grid_stride=False)
        if self.max_registers is not None:
            options["cuda_max_registers"] = self.max_registers  # Warp allows no launch bounds with it
        elif self.min_blocks is not None:
            options["launch_bounds"] = (self.block_dim, self.min_blocks)
        else:
            options["launch_bounds"] = self.block_dim
        if self.smem_spilling:
            options["enable_cuda_smem_spilling"] = True
        return options
