"""A few chunks integrated on this machine, now: what the optimiser's evaluator
(pistonnes.optimize.evaluate) and the re-evaluation of a sweep's picks
(pistonnes.sweep.reevaluate) run, without a sweep's folder, manifest or progress.

The chunks go to the sweep's ``local`` executor (pistonnes.sweep.executors): on a GPU
one job a chunk (one launch), on the CPU the chunk split into one job per worker thread;
the results are joined in the chunk's order. Each row is integrated alone (its own
thread of the lockstep batch), so a row's numbers do not depend on the chunk it is in.
"""

from __future__ import annotations

import numpy as np

from pistonnes.config import Config
from pistonnes.io.traces import load_pressure_traces, load_speed_traces
from pistonnes.model.layout import Model
from pistonnes.solver.devices import resolve_devices
from pistonnes.solver.host import available_cores
from pistonnes.solver.kernel_tuning import resolve_tuning, tuning_metadata
from pistonnes.sweep.batches import Drives, build_batch
from pistonnes.sweep.executors import Job, create_executor, warm_kernels
from pistonnes.sweep.grid import Chunk, Grid


class ChunkIntegrator:
    """Chunks of ``grid`` (the sweep of ``cfg``) integrated on ``device`` (default: the
    config's ``[solver] device``) with ``workers`` CPU threads (default: one per core);
    the kernels of the baseline and of the config's model are compiled (or loaded from
    Warp's cache) first. ``check_drives``: every drive's speed checked against the
    traces first, as a sweep does before it writes anything."""

    def __init__(
        self,
        cfg: Config,
        grid: Grid,
        device: str | None = None,
        tuning=None,
        workers: int | None = None,
        check_drives: bool = True,
    ):
        self.cfg = cfg
        self.tuning = resolve_tuning(tuning)
        self.devices = resolve_devices(device or cfg.solver.device)
        self.cuda = self.devices[0].startswith("cuda")
        self.drives = Drives(grid, load_pressure_traces(cfg), load_speed_traces(cfg))
        if check_drives:
            self.drives.check_all()
        self.workers = len(self.devices) if self.cuda else (workers or available_cores())
        self.compile_s = warm_kernels(cfg.solver, self.devices[0], cfg.model, self.tuning)
        self.executor = create_executor(
            "local",
            devices=self.devices,
            workers=self.workers,
            capacity=1,
            precision=cfg.solver.precision,
            tuning=self.tuning,
        )
        self.tuning_meta = tuning_metadata(self.tuning, self.cuda)
        self.integrate_s = 0.0  # the kernels' time, summed over jobs [s]

    @property
    def description(self) -> str:
        return self.executor.description

    def close(self) -> None:
        self.executor.close()

    def __enter__(self) -> ChunkIntegrator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def run(self, chunk: Chunk, grid: Grid, model: Model):
        """Integrate a chunk of ``grid`` as ``model``: one job on a GPU, one per worker on
        the CPU; the BatchResult of its rows in order."""
        parts = 1 if self.cuda else max(1, min(self.workers, len(chunk.ids)))
        bounds = np.linspace(0, len(chunk.ids), parts + 1).astype(int)
        futures = []
        for a, b in zip(bounds[:-1], bounds[1:], strict=True):
            sub = _slice(chunk, a, b)
            futures.append(
                self.executor.submit(Job(build_batch(grid, sub, self.drives, model), self.cfg.solver, model))
            )
        results = [f.result() for f in futures]
        self.integrate_s += sum(r.run_s for r in results)
        return _join(results, model)


def _slice(chunk: Chunk, a: int, b: int) -> Chunk:
    return Chunk(
        ids=chunk.ids[a:b],
        values={k: v[a:b] for k, v in chunk.values.items()},
        op_id=chunk.op_id[a:b],
        drive_id=chunk.drive_id[a:b],
        scenario=None if chunk.scenario is None else chunk.scenario[a:b],
        initial=None if chunk.initial is None else chunk.initial[a:b],
    )


def _join(results, model: Model):
    if len(results) == 1:
        return results[0]
    from pistonnes.solver.runner import BatchResult

    return BatchResult(
        stats=np.concatenate([r.stats for r in results]),
        flags=np.concatenate([r.flags for r in results]),
        history=None,
        compile_s=sum(r.compile_s for r in results),
        run_s=sum(r.run_s for r in results),
        model=model,
    )
