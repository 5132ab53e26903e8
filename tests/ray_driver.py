"""Sweeps on the Ray executor, run as a driver inside the test cluster's network
namespace (tests/ray_cluster.py) by tests/test_ray_executor.py; prints one JSON line.

``python -m tests.ray_driver SCENARIO CONFIG OUT CHUNK [--kill ray.kill|sigkill|all]
[--cancel-after N] [--resume] [--by-name] [--keep SECONDS]``:

- by name (``--by-name``): ``run_sweep(..., executor="ray")``, the address from the
  environment (RAY_ADDRESS) or none (a local Ray instance);
- otherwise an executor made here with the address of ``RAY_TEST_ADDRESS``, so that the
  driver can reach its actors: ``--kill`` kills, once the first design chunk is written,
  the actor that last started a chunk (``ray.kill``: for good; ``sigkill``: its worker
  process, which Ray restarts) or every actor (``all``).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time

import pistonnes
from pistonnes.errors import PistonnesError
from pistonnes.kernels import Tuning
from pistonnes.sweep.executors import create_executor
from tests import processes


def wait_for_nodes(n: int, timeout_s: float = 60.0) -> None:
    import ray

    deadline = time.monotonic() + timeout_s
    while len([x for x in ray.nodes() if x.get("Alive")]) < n:
        if time.monotonic() > deadline:
            raise RuntimeError(f"fewer than {n} Ray nodes alive after {timeout_s} s")
        time.sleep(0.2)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config")
    ap.add_argument("out")
    ap.add_argument("chunk", type=int)
    ap.add_argument("--kill", choices=["ray.kill", "sigkill", "all"])
    ap.add_argument("--cancel-after", type=int)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--by-name", action="store_true")
    ap.add_argument("--nodes", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--keep", type=float, default=0.0, help="the executor's keep_s: actors kept warm")
    args = ap.parse_args()

    report: dict = {}
    before = processes.ours()
    cancel = threading.Event()
    executor = "ray"
    if not args.by_name:
        import ray

        ray.init(address=os.environ["RAY_TEST_ADDRESS"], log_to_driver=False, logging_level="WARNING")
        wait_for_nodes(args.nodes)
        executor = create_executor(
            "ray",
            devices=[args.device],
            workers=None,
            capacity=args.chunk * pistonnes.load_config(args.config).solver.replicates,  # batch rows: a row a replicate
            precision="float64",
            tuning=Tuning(),
            keep_s=args.keep,
        )
        report["pids_before"] = [a.pid for a in executor.actors]

    def progress(p) -> None:
        if p.phase != "designs" or p.chunks_done < 1:
            return
        if args.cancel_after and p.chunks_done >= args.cancel_after:
            cancel.set()
        if args.kill and "killed" not in report:
            import ray

            busy = executor.busy_actors()
            victims = list(range(len(executor.actors))) if args.kill == "all" else busy[:1]
            report["killed"] = [{"actor": i, "pid": executor.actors[i].pid, "busy": i in busy} for i in victims]
            for i in victims:
                if args.kill == "sigkill":
                    os.kill(executor.actors[i].pid, signal.SIGKILL)
                else:
                    ray.kill(executor.actors[i].handle)

    t0 = time.perf_counter()
    try:
        result = pistonnes.run_sweep(
            args.config,
            args.out,
            executor=executor,
            resume=args.resume,
            progress=progress,
            cancel=cancel,
            device=args.device,
            chunk_size=args.chunk,
        )
        report.update(device=result.device, chunks_run=result.chunks_run, chunks_skipped=result.chunks_skipped)
        report["faults"] = result.faults
    except PistonnesError as exc:
        report.update(error_type=type(exc).__name__, error=str(exc))
    report["wall_s"] = time.perf_counter() - t0
    if not isinstance(executor, str):
        c = executor.counters
        report.update(reruns=c.reruns, actors_lost=c.actors_lost, nodes_used=len(c.nodes))
        report["pids_after"] = [a.pid for a in executor.actors if a.handle is not None]
        live = [a.handle for a in executor.actors if a.handle is not None]
        report["actors_after"] = where_all(ray, live, timeout_s=60.0)
        report["description"] = executor.description
        executor.close()
        import ray

        ray.shutdown()
    # a local Ray instance that the executor started ends with it
    report["left_behind"] = [p.cmdline[:120] for p in processes.left_behind(before, timeout_s=20.0)]
    print(json.dumps(report))
    sys.stdout.flush()


def where_all(ray, handles, timeout_s: float) -> list:
    """Each actor's ``where()``, waiting out an actor that Ray is still restarting (a
    SIGKILLed actor restarts, up to max_restarts, while the sweep goes on without it)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return ray.get([h.where.remote() for h in handles], timeout=max(1.0, deadline - time.monotonic()))
        except ray.exceptions.ActorUnavailableError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


if __name__ == "__main__":
    main()
