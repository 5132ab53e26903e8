"""The Ray executor against the local one, end to end: the same sweep, each run a fresh
process from start to exit (imports, the baselines, the designs, Parquet, the maps),
the modes taken in turn in every repeat so that a busy machine slows them alike; prints
a table of medians and the throughput of each mode relative to the local executor.

CPU (the issue's 20,000 designs on 2 cores; ``benchmarks/configs/scan_20k_cpu.toml``):

    python benchmarks/ray_executor.py --device cpu --repeats 3

modes: ``local`` (2 threads), ``ray-2x1`` (two one-CPU actors on a running one-node Ray
cluster of 2 CPUs, joined with its address), ``ray-1x2`` (one actor using both cores,
actor_cpus = 2), ``ray-own`` (two one-CPU actors of a Ray instance that the command
starts and stops itself), ``ray-warm`` (two one-CPU actors kept warm between sweeps,
``keep_s``, started by an untimed sweep on the same cluster just before).

GPU (one GPU, 1,048,576 designs; ``benchmarks/configs/scan_1m.toml``):

    python benchmarks/ray_executor.py --device cuda --repeats 3

modes: ``local`` (one thread for the GPU), ``ray-gpu`` (one actor of one GPU on a
running one-node cluster), ``ray-own`` (the same, the command's own Ray instance),
``ray-warm`` (the actor of an untimed sweep just before, kept warm: ``keep_s``).

Every Ray process runs in a network namespace of its own where loopback is the only
device (tests/ray_cluster.py; root is needed), so nothing Ray starts listens on, or
talks to, another address; the local executor's runs are made in one too, alike.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.ray_cluster import LoopbackCluster, run_isolated  # noqa: E402

KEEP_S = 300.0  # ray-warm: actors kept between sweeps (an untimed sweep on each new cluster starts them)
CONFIGS = {"cpu": ROOT / "benchmarks/configs/scan_20k_cpu.toml", "cuda": ROOT / "benchmarks/configs/scan_1m.toml"}
MODES = {
    "cpu": {
        "local": ("local", {}, False),
        "ray-2x1": ("ray", {"actor_cpus": 1}, True),
        "ray-1x2": ("ray", {"actor_cpus": 2}, True),
        "ray-own": ("ray", {"actor_cpus": 1}, False),
        "ray-warm": ("ray", {"actor_cpus": 1, "keep_s": KEEP_S}, True),
    },
    "cuda": {
        "local": ("local", {}, False),
        "ray-gpu": ("ray", {}, True),
        "ray-own": ("ray", {}, False),
        "ray-warm": ("ray", {"keep_s": KEEP_S}, True),
    },
}
RUN_S = 1200.0


def child(args) -> None:
    """One end-to-end sweep, as `pistonnes sweep` makes it, with the mode's executor."""
    from pistonnes.io.config import load_config_file
    from pistonnes.plots.sweep import draw_from_folder
    from pistonnes.sweep.scan import run_sweep

    executor, options, _ = MODES[args.device][args.child]
    if executor == "ray" and os.environ.get("BENCH_RAY_ADDRESS"):
        options = {**options, "address": os.environ["BENCH_RAY_ADDRESS"]}
    r = run_sweep(
        load_config_file(args.config),
        args.out,
        executor=executor,
        executor_options=options,
        device=args.device,
        draw_plots=lambda folder: draw_from_folder(folder, workers=0),
    )
    row = dict(sweep_s=r.wall_s, kernels_s=r.integrate_s, compile_s=r.compile_s, plots_s=r.plots_s, device=r.device)
    print(json.dumps(row))


def timed(runner, mode: str, args, work: Path, env: dict) -> dict:
    out = work / mode
    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, __file__, "--child", mode, "--device", args.device, "--config", str(args.config)]
    t0 = time.perf_counter()
    proc = runner(cmd + ["--out", str(out)], RUN_S, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{mode} failed: {proc.stderr[-3000:]}")
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["wall_s"] = wall
    shutil.rmtree(out, ignore_errors=True)
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    ap.add_argument("--config", type=Path)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--modes", help="comma-separated subset of the device's modes")
    ap.add_argument(
        "--no-warmup", action="store_true", help="skip the untimed first run that fills Warp's kernel cache"
    )
    ap.add_argument(
        "--no-netns",
        action="store_true",
        help="run Ray as it is, without a network namespace (a machine nothing can reach, where none may be made)",
    )
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    args.config = args.config or CONFIGS[args.device]
    if args.child:
        child(args)
        return
    modes = args.modes.split(",") if args.modes else list(MODES[args.device])
    work = Path(tempfile.mkdtemp(prefix="pn-bench-ray-"))
    env = dict(os.environ)
    env.pop("RAY_ADDRESS", None)
    token = work / "token"  # Ray's token authentication, for the command's own instance
    token.write_text(os.urandom(32).hex())
    env.update(RAY_AUTH_TOKEN_PATH=str(token), RAY_USAGE_STATS_ENABLED="0")
    cores = len(os.sched_getaffinity(0))
    rows: dict[str, list[dict]] = {m: [] for m in modes}
    try:
        if not args.no_warmup:  # compile the kernels once, so that no timed run does
            timed(functools.partial(run_isolated, netns=not args.no_netns), modes[0], args, work, env)
        for rep in range(args.repeats):
            for mode in [m for m in modes if not MODES[args.device][m][2]]:  # no cluster running
                isolated = functools.partial(run_isolated, netns=not args.no_netns)
                rows[mode].append(timed(isolated, mode, args, work, env))
                print(f"repeat {rep + 1} {mode}: {rows[mode][-1]['wall_s']:.1f} s", file=sys.stderr)
            on_cluster = [m for m in modes if MODES[args.device][m][2]]
            if on_cluster:
                gpus = 1 if args.device == "cuda" else 0
                store = 2_000_000_000 if args.device == "cuda" else 500_000_000
                cluster = LoopbackCluster(
                    nodes=1, cpus=cores, gpus=gpus, object_store_bytes=store, netns=not args.no_netns
                ).start()
                try:
                    for mode in on_cluster:
                        cenv = {**env, **cluster.env, "BENCH_RAY_ADDRESS": cluster.address}
                        if "keep_s" in MODES[args.device][mode][1]:  # its actors, started untimed
                            timed(cluster.run, mode, args, work, cenv)
                        rows[mode].append(timed(cluster.run, mode, args, work, cenv))
                        print(f"repeat {rep + 1} {mode}: {rows[mode][-1]['wall_s']:.1f} s", file=sys.stderr)
                finally:
                    left = cluster.stop()
                    if left:
                        print(f"warning: Ray processes outlived the cluster: {left}", file=sys.stderr)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    base = statistics.median(r["wall_s"] for r in rows["local"]) if rows.get("local") else None
    print(f"{args.config.name} on {args.device}, {args.repeats} repeats, medians (min):")
    print(
        "| mode | device (as recorded) | end to end [s] | run_sweep [s] | kernels [s] | kernel load [s] | maps [s] | throughput / local |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for mode, rs in rows.items():
        keys = ("wall_s", "sweep_s", "kernels_s", "compile_s", "plots_s")
        med = {k: statistics.median(r[k] for r in rs) for k in keys}
        low = min(r["wall_s"] for r in rs)
        ratio = f"{base / med['wall_s']:.1%}" if base else "n/a"
        print(
            f"| {mode} | {rs[0]['device']} | {med['wall_s']:.1f} ({low:.1f}) | {med['sweep_s']:.1f} | "
            f"{med['kernels_s']:.1f} | {med['compile_s']:.2f} | {med['plots_s']:.1f} | {ratio} |"
        )
    print("runs [s]: " + "; ".join(f"{m} " + ", ".join(f"{r['wall_s']:.1f}" for r in rs) for m, rs in rows.items()))


if __name__ == "__main__":
    main()
