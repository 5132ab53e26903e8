"""The compiler's resource report for the integrator kernels, without a GPU.

Warp compiles each kernel ahead of time to PTX for the target architecture (its bundled
NVRTC), and ptxas (from a CUDA toolkit on PATH or in /usr/local/cuda/bin) assembles it
with -v: registers per thread, stack frame, spill stores and loads. The PTX is lowered to
the ptxas's own PTX version when Warp's NVRTC is newer.

    python benchmarks/kernel_resources.py [--arch 90] [--keep DIR] [--variants "min_blocks=none;accept=branch"]
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def ptxas_path() -> str:
    for p in (shutil.which("ptxas"), "/usr/local/cuda/bin/ptxas"):
        if p and Path(p).exists():
            return p
    raise SystemExit("ptxas not found: install a CUDA toolkit (it only assembles, no GPU needed)")


def ptx_version(ptxas: str) -> str:
    out = subprocess.run([ptxas, "--version"], capture_output=True, text=True).stdout
    release = re.search(r"release (\d+)\.(\d+)", out)
    major, minor = int(release.group(1)), int(release.group(2))
    return f"{major - 4}.{minor}"  # CUDA 13.0 -> PTX 9.0, 12.8 -> 8.8


def report(ptx: Path, arch: int, ptxas: str) -> dict:
    text = ptx.read_bytes().replace(b"\x00", b"").decode()
    text = re.sub(r"^\.version \S+", f".version {ptx_version(ptxas)}", text, count=1, flags=re.M)
    src = ptx.with_suffix(".fixed.ptx")
    src.write_text(text)
    out = subprocess.run(
        [ptxas, f"-arch=sm_{arch}", "-v", str(src), "-o", str(ptx.with_suffix(".cubin"))],
        capture_output=True,
        text=True,
    )
    if out.returncode:
        raise SystemExit(out.stderr)
    # the forward kernel is the entry whose name has no "backward"
    entries = re.split(r"ptxas info\s+: Compiling entry function '", out.stderr)[1:]
    for e in entries:
        name = e.split("'")[0]
        if "backward" in name:
            continue
        regs = int(re.search(r"Used (\d+) registers", e).group(1))
        stack, stores, loads = (
            int(x)
            for x in re.search(
                r"(-?\d+) bytes stack frame, (-?\d+) bytes spill stores, (-?\d+) bytes spill loads", e
            ).groups()
        )
        smem = re.search(r"(\d+) bytes smem", e)
        return dict(
            registers=regs, stack=stack, spill_stores=stores, spill_loads=loads, smem=int(smem.group(1)) if smem else 0
        )
    raise SystemExit("no forward kernel in the ptxas report")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", type=int, default=90)
    ap.add_argument("--keep", help="keep the PTX and cubins here")
    ap.add_argument("--variants", default="", help="';'-separated kernel tunings (Tuning.from_spec); '' is the default")
    args = ap.parse_args(argv)
    import warp as wp

    from benchmarks.integrator import variant
    from pistonnes.config import Config
    from pistonnes.kernels import integrator_kernel

    ptxas = ptxas_path()
    work = Path(args.keep or tempfile.mkdtemp(prefix="pistonnes-ptx-"))
    work.mkdir(parents=True, exist_ok=True)
    print(
        "| kernel | precision | tuning | registers/thread | stack frame [B] | spill stores [B] | spill loads [B] | shared memory a block [B] |\n|---|---|---|---|---|---|---|---|"
    )
    for spec in args.variants.split(";"):
        tuning, predictor = variant(spec)
        tuning = tuning.for_device(True)
        predictor = predictor or Config().solver.predictor
        for precision, real in (("float64", wp.float64), ("float32", wp.float32)):
            for absorber in (False, True):
                kernel = integrator_kernel(real, absorber, False, tuning, predictor)
                paths = wp.compile_aot_module(kernel.module, arch=args.arch, module_dir=str(work), use_ptx=True)
                r = report(Path(paths[0]), args.arch, ptxas)
                print(
                    f"| {'3dof' if absorber else '2dof'} | {precision} | {spec or 'default'} | {r['registers']} | {r['stack']} | {r['spill_stores']} | {r['spill_loads']} | {r['smem']} |",
                    flush=True,
                )
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
