"""The code the kernels run, fingerprinted, for a change that must leave it alone (a
rename, a split of the integrator into its pieces): the x86-64 disassembly of the CPU
objects and the PTX of the CUDA builds, without a GPU, names normalised.

    python benchmarks/kernel_code.py OUT [--checkout DIR] [--against OTHER_OUT]

Writes OUT/<kernel>.<target>.txt and OUT/summary.json (a SHA-256 per text) for the
integrator kernel (float64 and float32; the 2-DOF piston, one and two pendulums; with
and without a history; both acceptances; the predictor's orders) on the CPU and for
sm_90, and the probe and series kernels on the CPU, of the pistonnes at ``--checkout``
(default: this one; another revision: ``git worktree add`` or ``git archive`` it).
``--against`` compares with another run's summary and exits 1 on a difference. Equal
texts mean equal instructions: the same bits on the CPU, the same registers and speed on
a GPU (ptxas assembles the same PTX). Needs objdump (binutils).
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]


def normalised(text: str) -> str:
    """Warp's names without their hashes and Python scopes, which a move renames."""
    text = re.sub(r"\w*integrate_[0-9a-f]{8}", "KERNEL", text)
    text = re.sub(r"\w*__locals__([A-Za-z]\w*?)_[0-9a-f]{8}(?=_cpu)", r"KERNEL_\1", text)
    return re.sub(r"\w*__locals__\w*", "LOCAL", text)


def cpu_text(obj: Path) -> str:
    """The kernel functions' disassembly (offsets from each function's start, jump and
    call targets by name), the other functions' sorted, and the constant sections."""
    dis = subprocess.run(
        ["objdump", "-d", "-r", "--no-show-raw-insn", "-M", "intel", str(obj)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    functions, name, base = {}, None, 0
    for line in dis.splitlines():
        head = re.match(r"^([0-9a-f]+) <(.+)>:$", line)
        if head:
            name, base = normalised(head.group(2)), int(head.group(1), 16)
            functions[name] = []
            continue
        body = re.match(r"^\s*([0-9a-f]+):\s*(.*)$", line)
        if name is None or body is None:
            continue
        target = re.sub(
            r"\b[0-9a-f]+ <([^>+]+)(\+0x[0-9a-f]+)?>",
            lambda m: f"<{normalised(m.group(1))}{m.group(2) or ''}>",
            body.group(2),
        )
        functions[name].append(f"{int(body.group(1), 16) - base:x}: {normalised(target)}")
    sections = [f"-j{s}" for s in (".rodata", ".rodata.cst4", ".rodata.cst8", ".rodata.cst16", ".rodata.cst32")]
    constants = subprocess.run(["objdump", "-s", *sections, str(obj)], capture_output=True, text=True).stdout
    constants = "\n".join(ln for ln in constants.splitlines() if "file format" not in ln and str(obj) not in ln)
    kernels = [f"== {k}\n" + "\n".join(v) for k, v in sorted(functions.items()) if "KERNEL" in k]
    others = sorted("\n".join(v) for k, v in functions.items() if "KERNEL" not in k)
    return "\n".join(kernels) + "\n== others\n" + "\n--\n".join(others) + "\n== constants\n" + constants


def ptx_text(ptx: Path) -> str:
    """The PTX from its first entry or function on (the headers name the module)."""
    text = ptx.read_bytes().replace(b"\x00", b"").decode()
    start = min(i for i in (text.find(".entry"), text.find(".func")) if i >= 0)
    return normalised(text[text.rfind("\n", 0, start) :])


def builds():
    """(name, kernel, targets) of every kernel fingerprinted."""
    import warp as wp

    import pistonnes
    from pistonnes.kernels import Tuning, integrator_kernel
    from pistonnes.kernels.probe import acceleration_kernel
    from pistonnes.kernels.series import build as series_kernels

    if (Path(pistonnes.__file__).parent / "model").is_dir():
        from pistonnes.model.layout import pendulums
    else:  # a revision before the package's re-layout (issue 29)
        from pistonnes.layout import pendulums

    reals = {"float64": wp.float64, "float32": wp.float32}
    cases = [
        (p, n, record, accept, 4)
        for p, n, record, accept in itertools.product(reals, (0, 1, 2), (0, 1), ("branch", "select"))
    ]
    cases += [("float64", 1, 0, accept, order) for order in (1, 2, 3, 5) for accept in ("branch", "select")]
    for precision, n, record, accept, order in cases:
        name = f"integrate-{precision}-p{n}-record{record}-{accept}-order{order}"
        for cuda, target in ((False, "cpu"), (True, "sm90")):
            tuning = Tuning(accept=accept).for_device(cuda)
            yield name, integrator_kernel(reals[precision], pendulums(n), bool(record), tuning, order), target
    for precision, n in itertools.product(reals, (0, 1, 2)):
        yield f"probe-{precision}-p{n}", acceleration_kernel(reals[precision], pendulums(n)), "cpu"
        for j, kernel in enumerate(series_kernels(reals[precision], pendulums(n))):
            yield f"series{j}-{precision}-p{n}", kernel, "cpu"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--checkout", default=str(HERE), help="the checkout whose kernels to fingerprint")
    ap.add_argument("--against", help="another run's OUT, to compare with")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(args.checkout).resolve()))
    import warp as wp

    wp.config.quiet = True
    wp.init()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {}
    for name, kernel, target in builds():
        with tempfile.TemporaryDirectory() as work:
            if target == "cpu":
                paths = wp.compile_aot_module(kernel.module, device="cpu", module_dir=work)
                text = cpu_text(Path(paths[0]))
            else:
                paths = wp.compile_aot_module(kernel.module, arch=90, use_ptx=True, module_dir=work)
                text = ptx_text(Path(paths[0]))
        key = f"{name}.{target}"
        (out / f"{key}.txt").write_text(text)
        summary[key] = hashlib.sha256(text.encode()).hexdigest()
    (out / "summary.json").write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
    import pistonnes

    print(f"{len(summary)} kernel builds of {Path(pistonnes.__file__).parent} fingerprinted into {out}")
    if args.against:
        other = json.loads((Path(args.against) / "summary.json").read_text())
        differ = sorted(k for k in summary.keys() | other.keys() if summary.get(k) != other.get(k))
        print(f"{len(summary) - len(differ)} the same as in {args.against}, {len(differ)} differ: {', '.join(differ)}")
        if differ:
            raise SystemExit(1)


if __name__ == "__main__":
    main()
