"""What replicates cost end to end: a sweep with the default settings (replicates,
the decay-time warm-up) against the same sweep with the settings before them (one start,
warm-up until stationary within 40 cycles), in one process on one device, inside
run_sweep (start-up, integration, writing and maps; kernel compilation apart).

    python benchmarks/replicates_cost.py --device cuda configs/paper.toml benchmarks/configs/scan_1m.toml
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pistonnes  # noqa: E402

# the settings before replicates: one start, the 40-cycle warm-up rule
BEFORE = {"replicates": 1, "warmup_decay_times": 0.0, "max_warmup_cycles": 40, "settle_budget_cycles": 1000}


def run(path: Path, solver: dict, device: str, plots: bool) -> dict:
    sections = tomllib.loads(path.read_text())
    sections["solver"] = {**sections.get("solver", {}), **solver}
    if not plots:
        sections["plots"] = {"maps": []}
    cfg = pistonnes.load_config(sections)
    out = Path(tempfile.mkdtemp(prefix="pistonnes-cost-"))
    try:
        r = pistonnes.run_sweep(cfg, out / "sweep", device=device)
        rows = r.n_designs * cfg.solver.replicates
        return dict(
            config=path.name,
            settings="before" if solver else "default",
            replicates=cfg.solver.replicates,
            designs=r.n_designs,
            rows=rows,
            wall_s=r.wall_s,
            compile_s=r.compile_s,
            work_s=r.work_s,
            kernels_s=r.integrate_s,
            write_s=r.write_s,
            plots_s=r.plots_s,
            ok=r.status_counts.get("ok", 0),
        )
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="+", type=Path)
    ap.add_argument("--device", default="auto")
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    for path in args.configs:
        for solver in (BEFORE, {}):
            rows.append(run(path, solver, args.device, not args.no_plots))
            print(rows[-1], flush=True)
    head = list(rows[0])
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for row in rows:
        print("| " + " | ".join(f"{v:.2f}" if isinstance(v, float) else str(v) for v in row.values()) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
