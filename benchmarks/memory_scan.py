"""Peak host memory of a sweep against its design count and its chunk size.

Runs scans of a few steps per design (one 720 deg cycle at a 20 us step: 1,714 steps,
coarse but still resolving the contacts, so that every row is a complete one: the
physics is not the point here) into temporary folders, each in a fresh process, and prints the
peak resident memory of that process and its workers. A grid expanded lazily in chunks
keeps that peak set by the chunk size, whatever the number of designs.

    python benchmarks/memory_scan.py --designs 1000000,10000000 --chunks 65536,262144 [--device cpu]
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
from pistonnes.io.config import load_config_text
from pistonnes.sweep.scan import run_sweep
text, out, device, chunk, workers = sys.argv[1:6]
cfg = load_config_text(text)
t0 = time.perf_counter()
r = run_sweep(cfg, out, device=device, chunk_size=int(chunk), workers=int(workers))
self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(json.dumps(dict(n=r.n_designs, wall=time.perf_counter() - t0, self_mb=self_kb / 1024, child_mb=child_kb / 1024, status=r.status_counts)))
"""


def scan_config(n_designs: int) -> str:
    side = int(math.isqrt(n_designs))
    while n_designs % side:
        side -= 1
    return (
        "[solver]\nwarmup_cycles = 0\neval_cycles = 1\ndt = 2e-5\n"
        f"[sweep]\nlimit = {n_designs}\n"
        f"k_t = {{start = 10.0, stop = 110.0, num = {side}}}\n"
        f"c_t = {{start = 0.0, stop = 0.045, num = {n_designs // side}}}\n"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", default="1000000,10000000")
    ap.add_argument("--chunks", default="65536,262144")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    rows = []
    for chunk in (int(c) for c in args.chunks.split(",")):
        for n in (int(d) for d in args.designs.split(",")):
            work = Path(tempfile.mkdtemp(prefix="pistonnes-mem-"))
            try:
                proc = subprocess.run(
                    [
                        sys.executable,
                        "-c",
                        CHILD,
                        scan_config(n),
                        str(work / "out"),
                        args.device,
                        str(chunk),
                        str(args.workers),
                    ],
                    capture_output=True,
                    text=True,
                )
                if proc.returncode != 0:
                    sys.exit(proc.stderr)
                r = json.loads(proc.stdout.strip().splitlines()[-1])
                size = sum(f.stat().st_size for f in (work / "out" / "designs").iterdir()) / 2**20
            finally:
                shutil.rmtree(work, ignore_errors=True)
            if r["status"].get("diverged"):
                sys.exit(f"expected complete rows, got {r['status']}")
            rows.append((r["n"], chunk, r["self_mb"], r["child_mb"], r["wall"], size))
            print(
                f"  designs {r['n']:>11,}  chunk {chunk:>8,}  peak RSS main {r['self_mb']:7.0f} MB  workers {r['child_mb']:6.0f} MB  wall {r['wall']:7.1f} s  dataset {size:7.0f} MB",
                flush=True,
            )
    print(f"\nmemory_scan on {args.device} ({time.strftime('%Y-%m-%d')}): peak host memory per process")
    print(
        "| designs | chunk size | peak RSS, main process [MB] | peak RSS, largest worker [MB] | wall [s] | dataset on disk [MB] |"
    )
    print("|---|---|---|---|---|---|")
    for n, chunk, a, b, w, s in rows:
        print(f"| {n:,} | {chunk:,} | {a:.0f} | {b:.0f} | {w:.1f} | {s:.0f} |")


if __name__ == "__main__":
    main()
