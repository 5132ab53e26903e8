"""The compiler's resource report for the integrator kernels, without a GPU.

Warp compiles each kernel ahead of time to PTX for the target architecture (its bundled
NVRTC), and ptxas (from a CUDA toolkit on PATH or in /usr/local/cuda/bin) assembles it
with -v: registers per thread, stack frame, spill stores and loads. The PTX is lowered to
the ptxas's own PTX version when Warp's NVRTC is newer.

    python benchmarks/kernel_resources.py [--arch 90] [--keep DIR] [--variants "min_blocks=none;accept=branch"] [--pendulums 0,1,2,3]

``--pendulums`` picks the models (0: the 2-DOF baseline, 1: the one-pendulum model, n:
n pendulums on the pin). Besides ptxas's report, each row counts the kernel's PTX
instructions (all, and the floating-point arithmetic of its precision: fma, mul,
add/sub, div, sqrt), a measure of its work that does not depend on the register
allocation.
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


FLOAT_OPS = ("fma", "mul", "add", "sub", "div", "sqrt")


def ptx_counts(text: str, precision: str) -> dict:
    """Instructions of the forward kernel's PTX: all of them, and those of FLOAT_OPS on
    the precision's type (f64 or f32)."""
    body = text.split(".entry", 1)[1] if ".entry" in text else text
    lines = [ln.strip() for ln in body.splitlines()]
    code = [ln for ln in lines if ln and not ln.startswith(("//", ".", "{", "}", "$")) and ln.endswith(";")]
    kind = "f64" if precision == "float64" else "f32"
    ops = {op: sum(1 for ln in code if ln.startswith(op + ".") and f".{kind}" in ln.split()[0]) for op in FLOAT_OPS}
    return dict(instructions=len(code), **ops)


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
            registers=regs,
            stack=stack,
            spill_stores=stores,
            spill_loads=loads,
            smem=int(smem.group(1)) if smem else 0,
            text=text,
        )
    raise SystemExit("no forward kernel in the ptxas report")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", type=int, default=90)
    ap.add_argument("--keep", help="keep the PTX and cubins here")
    ap.add_argument("--variants", default="", help="';'-separated kernel tunings (Tuning.from_spec); '' is the default")
    ap.add_argument("--pendulums", default="0,1", help="models: pendulums on the pin, comma-separated (0: 2-DOF)")
    args = ap.parse_args(argv)
    import warp as wp

    from benchmarks.integrator import variant
    from pistonnes.config import Config
    from pistonnes.kernels import integrator_kernel
    from pistonnes.model.layout import pendulums

    ptxas = ptxas_path()
    work = Path(args.keep or tempfile.mkdtemp(prefix="pistonnes-ptx-"))
    work.mkdir(parents=True, exist_ok=True)
    print(
        "| kernel | precision | tuning | registers/thread | stack frame [B] | spill stores [B] | spill loads [B] | shared memory a block [B] | PTX instructions | fma | mul | add | sub | div | sqrt |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    for spec in args.variants.split(";"):
        tuning, predictor = variant(spec)
        tuning = tuning.for_device(True)
        predictor = predictor or Config().solver.predictor
        for precision, real in (("float64", wp.float64), ("float32", wp.float32)):
            for n in (int(x) for x in args.pendulums.split(",")):
                model = pendulums(n)
                kernel = integrator_kernel(real, model, False, tuning, predictor)
                paths = wp.compile_aot_module(kernel.module, arch=args.arch, module_dir=str(work), use_ptx=True)
                r = report(Path(paths[0]), args.arch, ptxas)
                c = ptx_counts(r["text"], precision)
                ops = " | ".join(str(c[op]) for op in FLOAT_OPS)
                print(
                    f"| {model.name} | {precision} | {spec or 'default'} | {r['registers']} | {r['stack']} | {r['spill_stores']} | {r['spill_loads']} | {r['smem']} | {c['instructions']} | {ops} |",
                    flush=True,
                )
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
