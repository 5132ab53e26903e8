"""The host side of a sweep, timed apart from the kernels (issue 20): the maps phase, the
best-design lines of the summary, and the per-chunk tables and Parquet writing.

Each phase runs in a fresh process, so that its peak resident memory is its own and its
imports are timed apart from its work. Prints one table: phase, rows, seconds (work
only), imports [s], peak RSS [MB] of the process (and of its drawing workers).

    # against a finished sweep folder (a real one, e.g. on the GPU machine):
    python benchmarks/host_path.py time /path/to/sweep [--workers 0] [--phases maps,best]
    # a synthetic dataset of a config's grid, rows drawn from a real (small) sweep:
    python benchmarks/host_path.py make --source /tmp/paper --config benchmarks/configs/scan_1m.toml --out /tmp/syn1m
    # one GPU chunk's host work (design_frame, to_arrow, write_chunk) on made-up stats:
    python benchmarks/host_path.py chunk --rows 262144

``make`` writes a folder with the schema, metadata and manifest of a real finished sweep
(``--source``, e.g. ``pistonnes sweep configs/paper.toml --out /tmp/paper --device cpu``),
over the designs of ``--config``'s grid: each row is a random row of the source with its
ΔV and se columns perturbed by a few percent (each operating point takes one of the
source's, whose baseline columns its rows share), in chunks of 262,144 rows (the GPU
chunk), so that the read and the maps do the work a real dataset of that size takes.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
phase, folder, workers = sys.argv[1], sys.argv[2], int(sys.argv[3])
if phase == "maps":
    from pistonnes.plots.sweep import draw_from_folder
elif phase == "best":
    from pistonnes.cli.main import _best_lines
import numpy, pandas, pyarrow  # noqa: the imports a sweep has made by then
def cpu():
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime
c1 = cpu()
t1 = time.perf_counter()
if phase == "maps":
    drawn = draw_from_folder(folder, workers=workers)
    rows = len(drawn.paths)
    text = drawn.reason
elif phase == "best":
    text = _best_lines(folder)
    rows = 0
t2 = time.perf_counter()
c2 = cpu()
self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(json.dumps(dict(imports=t1 - t0, work=t2 - t1, cpu=c2 - c1, self_mb=self_kb / 1024, child_mb=child_kb / 1024, figures=rows, text=text)))
"""


def _rows(folder: Path) -> int:
    import pyarrow.dataset as pads

    return pads.dataset(str(folder / "designs"), format="parquet").count_rows()


def _run_child(phase: str, folder: Path, workers: int) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, phase, str(folder), str(workers)], capture_output=True, text=True, check=False
    )
    if out.returncode != 0:
        sys.exit(f"host_path: phase {phase} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _table(rows: list[tuple]) -> None:
    print(
        f"{'phase':<34s} {'rows':>11s} {'seconds':>8s} {'cpu s':>7s} {'imports':>8s} {'peak RSS MB':>12s} {'workers MB':>11s}"
    )
    for phase, n, seconds, cpu, imports, rss, child in rows:
        cpu = f"{cpu:7.2f}" if cpu == cpu else "      -"
        print(f"{phase:<34s} {n:>11,d} {seconds:>8.2f} {cpu} {imports:>8.2f} {rss:>12.0f} {child:>11.0f}")


def cmd_time(args) -> None:
    folder = Path(args.folder)
    n = _rows(folder)
    rows = []
    for phase in args.phases.split(","):
        for _ in range(args.repeat):
            r = _run_child(phase, folder, args.workers)
            name = f"maps ({r['figures']} figures, workers={args.workers})" if phase == "maps" else "best lines"
            rows.append((name, n, r["work"], r["cpu"], r["imports"], r["self_mb"], r["child_mb"]))
            if args.show and r["text"]:
                print(r["text"])
    _table(rows)


def cmd_make(args) -> None:
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pistonnes.io.config import load_config
    from pistonnes.io.dataset import SweepFolder
    from pistonnes.sweep.grid import parse_sweep
    from pistonnes.sweep.scan import GPU_CHUNK, _metadata_axes, sweep_hash

    source = Path(args.source)
    parts = sorted((source / "designs").glob("*.parquet"))
    real = pa.concat_tables([pq.read_table(p) for p in parts])
    cfg = load_config(args.config)
    grid = parse_sweep(cfg)
    source_axes = {a["column"] for a in json.loads(real.schema.metadata[b"pistonnes.axes"])}
    target_axes = {a.column for a in grid.axes}
    real = real.drop_columns(sorted(source_axes - target_axes))
    meta = dict(real.schema.metadata)
    meta[b"pistonnes.config"] = json.dumps(cfg.to_dict()).encode()
    meta[b"pistonnes.config_hash"] = json.dumps(sweep_hash(cfg)).encode()
    meta[b"pistonnes.axes"] = json.dumps(_metadata_axes(grid)).encode()
    meta[b"pistonnes.device"] = json.dumps("synthetic (benchmarks/host_path.py make)").encode()
    schema = real.schema.with_metadata(meta)
    perturbed = [
        c for c in real.column_names if c.startswith("dV_") and pa.types.is_floating(real.schema.field(c).type)
    ]
    out = Path(args.out)
    folder = SweepFolder(out)
    out.mkdir(parents=True, exist_ok=True)
    folder.reset_staging()
    rng = np.random.default_rng(1)
    source_ops = real["op_id"].to_numpy()
    _, counts = np.unique(source_ops, return_counts=True)  # rows of each source operating point
    rows_by_op = np.argsort(source_ops, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    size = args.chunk or GPU_CHUNK
    chunks = {}
    t0 = time.perf_counter()
    for k, start in enumerate(range(0, grid.size, size)):
        chunk = grid.chunk(start, min(start + size, grid.size))
        # each operating point takes one of the source's, and each design a random row of
        # it: the baseline columns are one operating point's, as in a real sweep
        source_op = (np.arange(grid.n_ops) % len(counts))[chunk.op_id]
        pick = rows_by_op[starts[source_op] + rng.integers(0, counts[source_op])]
        table = real.take(pick)
        columns = {}
        for name in real.column_names:
            col = table[name]
            if name == "design_id":
                col = pa.array(chunk.ids)
            elif name == "op_id":
                col = pa.array(chunk.op_id)
            elif name in perturbed:
                v = col.to_numpy(zero_copy_only=False)
                col = pa.array(v * (1 + 0.05 * rng.standard_normal(len(v))), mask=~np.isfinite(v))
            columns[name] = col
        for a in grid.axes:
            columns[a.column] = pa.array(chunk.values[a.name])
        status = np.asarray(columns["status"].to_numpy(zero_copy_only=False), dtype=object)
        files = folder.write_chunk(k, pa.Table.from_arrays([columns[c] for c in schema.names], schema=schema))
        values, n_status = np.unique(status, return_counts=True)
        chunks[str(k)] = {
            "files": files,
            "rows": len(chunk.ids),
            "status": dict(zip(values.tolist(), n_status.tolist(), strict=True)),
        }
        print(f"  chunk {k}: {len(chunk.ids):,} rows, {time.perf_counter() - t0:.0f} s", flush=True)
    folder.publish_designs()
    (out / "baselines.parquet").write_bytes((source / "baselines.parquet").read_bytes())
    manifest = json.loads((source / "manifest.json").read_text())
    manifest.update(chunks=chunks, n_chunks=len(chunks), chunk_size=size, n_designs=grid.size, complete=True)
    manifest["plots"] = cfg.plots.to_dict()
    manifest["config"] = {k: v for k, v in cfg.to_dict().items() if k != "plots"}
    folder.write_manifest(manifest)
    print(f"host_path make: {grid.size:,} designs in {out} ({time.perf_counter() - t0:.0f} s)")


CHUNK_CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
import numpy as np
from pistonnes.io.config import load_config_text
from pistonnes.io.dataset import SweepFolder
from pistonnes.io.parquet import to_arrow
from pistonnes.model.layout import BASELINE, ONE_PENDULUM, S_CYCLES, S_MAXITER_STEPS, S_STATIONARY, S_BORE_MIN, S_STEPS, S_EVALS, S_WARMUP
from pistonnes.sweep.grid import parse_sweep
from pistonnes.solver.runner import BatchResult
from pistonnes.sweep.tables import baseline_frame, design_frame, parameter_units
t1 = time.perf_counter()
rows, out = int(sys.argv[1]), sys.argv[2]
side = int(rows ** 0.5)
cfg = load_config_text(f"[sweep]\nk_t = {{start = 5.0, stop = 200.0, num = {side}}}\nc_t = {{start = 0.0, stop = 0.06, num = {rows // side}}}\n")
grid = parse_sweep(cfg)
rng = np.random.default_rng(0)
def stats(n, model):
    s = rng.uniform(0.5, 2.0, (n, model.n_stats))
    s[:, S_CYCLES] = 20; s[:, S_STATIONARY] = 1; s[:, S_MAXITER_STEPS] = 0; s[:, S_STEPS] = 2e4
    s[:, S_EVALS] = 3e4; s[:, S_WARMUP] = 10; s[rng.random(n) < 0.02, S_BORE_MIN] = -1
    s[rng.random(n) < 0.02, S_STATIONARY] = 0
    return s
op = grid.op_chunk(0, grid.n_ops)
base = baseline_frame(grid, op, BatchResult(stats(grid.n_ops, BASELINE), np.zeros(grid.n_ops, np.int32), None, 0, 0, model=BASELINE))
base = base.set_index("op_id", drop=False).sort_index()
chunk = grid.chunk(0, grid.size)
res = BatchResult(stats(grid.size, ONE_PENDULUM), np.zeros(grid.size, np.int32), None, 0, 0, model=ONE_PENDULUM)
folder = SweepFolder(out); folder.reset_staging()
t2 = time.perf_counter(); frame = design_frame(grid, chunk, res, base)
t3 = time.perf_counter(); table = to_arrow(frame, {"config": cfg.to_dict()}, parameter_units(grid))
t4 = time.perf_counter(); folder.write_chunk(0, table)
t5 = time.perf_counter(); counts = frame["status"].astype(str).value_counts().to_dict()
t6 = time.perf_counter()
kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps(dict(n=grid.size, imports=t1 - t0, frame=t3 - t2, arrow=t4 - t3, write=t5 - t4, counts=t6 - t5, mb=kb / 1024)))
"""


def cmd_chunk(args) -> None:
    import tempfile

    with tempfile.TemporaryDirectory(prefix="pistonnes-host-") as tmp:
        rows = []
        for _ in range(args.repeat):
            out = subprocess.run(
                [sys.executable, "-c", CHUNK_CHILD, str(args.rows), tmp], capture_output=True, text=True, check=False
            )
            if out.returncode != 0:
                sys.exit(f"host_path: chunk failed:\n{out.stderr}")
            r = json.loads(out.stdout.strip().splitlines()[-1])
            for key, name in (
                ("frame", "chunk: design_frame"),
                ("arrow", "chunk: to_arrow"),
                ("write", "chunk: write_chunk"),
                ("counts", "chunk: status counts"),
            ):
                rows.append((name, r["n"], r[key], float("nan"), r["imports"], r["mb"], 0.0))
    _table(rows)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("time", help="time the maps and the best lines on a finished sweep folder")
    p.add_argument("folder")
    p.add_argument("--workers", type=int, default=0, help="drawing processes (0: one per core, as the command line)")
    p.add_argument("--phases", default="maps,best")
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--show", action="store_true", help="print the best lines too")
    p.set_defaults(func=cmd_time)
    p = sub.add_parser("make", help="write a synthetic finished sweep of a config's grid from a real one's rows")
    p.add_argument("--source", required=True)
    p.add_argument("--config", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--chunk", type=int, default=0)
    p.set_defaults(func=cmd_make)
    p = sub.add_parser("chunk", help="time one chunk's host work: tables, Arrow, Parquet")
    p.add_argument("--rows", type=int, default=262_144)
    p.add_argument("--repeat", type=int, default=1)
    p.set_defaults(func=cmd_chunk)
    args = ap.parse_args(argv)
    args.func(args)


if __name__ == "__main__":
    main()
