"""Where a sweep's chunks run: the :class:`Executor` protocol and the registry by name.

A sweep hands an executor one :class:`Job` per chunk (a batch of designs, the solver
settings, 2-DOF or 3-DOF) and gets back a ``concurrent.futures.Future`` of its
``BatchResult``. Every job is integrated independently of the others, so the dataset does
not depend on which executor, or which of its workers, ran a chunk
(tests/test_executors.py). Jobs and results are plain picklable data (numpy arrays and
frozen dataclasses), so an executor may send them to other processes or machines.

Registered executors (``--executor NAME``, ``run_sweep(..., executor=NAME)``):

- ``local`` (the default): threads of this process, one per CPU core, or one per CUDA
  device (executors/local.py);
- ``processes``: worker processes, one per CPU core or one per CUDA device
  (executors/processes.py);
- ``ray``: Ray actors on a cluster, one per GPU or per CPU (executors/ray.py, an optional
  extra: ``pip install -e ".[ray]"``).

A new executor is one module holding a class that takes the factory's keyword arguments
(below) and one entry in :data:`EXECUTORS`; nothing in the sweep changes. Its factory
arguments: ``devices`` (resolved Warp aliases: ['cpu'] or ['cuda:0', ...]), ``workers``
(CPU workers wanted, None for one per core), ``capacity`` (designs per chunk, for
workspaces sized once), ``precision`` ('float64' or 'float32'), ``tuning`` (a
``pistonnes.kernels.Tuning``, speed only) and the options named in the class's
``OPTIONS`` (e.g. a cluster's ``address``). A class may also define a classmethod
``check_options(options)`` that raises an ExecutorError before the sweep's folder is
touched (its client missing, its cluster not answering).

An executor whose workers run in processes of their own on other machines (Ray's actors)
sets ``REMOTE = True`` and defines ``warm_kernels(solver, model) -> seconds``: the sweep
then takes the device kind as asked ('cuda': a GPU per worker, given by the cluster)
instead of looking for it on this machine, and has the workers load the kernels where
they run, instead of loading them here (no CUDA context on the driver, which may have no
GPU).

An executor that reruns chunks after a worker failure defines ``faults() -> dict``
(:data:`NO_FAULTS`'s keys: chunks rerun, actors and nodes lost, and which); the sweep
records it in its summary, its files' metadata and its manifest (``executor_faults``).
One that defines none has none to report (zeros).

Part of pistonnes.sweep: may import the layers up to pistonnes.solver
(docs/architecture.md).
"""

from __future__ import annotations

import concurrent.futures as cf
import importlib
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from pistonnes.config import Solver
from pistonnes.errors import ExecutorError
from pistonnes.model.layout import Model

if TYPE_CHECKING:
    from pistonnes.kernels import Tuning
    from pistonnes.solver.runner import Batch, BatchResult

# name -> "module:class", imported when asked for (an executor's own dependencies, a
# cluster client say, load only when it is used)
EXECUTORS: dict[str, str] = {
    "local": "pistonnes.sweep.executors.local:LocalExecutor",
    "processes": "pistonnes.sweep.executors.processes:ProcessExecutor",
    "ray": "pistonnes.sweep.executors.ray:RayExecutor",
}
DEFAULT_EXECUTOR = "local"


@dataclass(frozen=True)
class Job:
    """One chunk's work: integrate ``batch`` with ``solver``'s settings as ``model``
    (a layout.Model: the 2-DOF baseline, one pendulum, n pendulums)."""

    batch: Batch
    solver: Solver
    model: Model


@runtime_checkable
class Executor(Protocol):
    """Runs jobs and hands back futures of their results.

    ``workers``: how many jobs it runs at once (the sweep keeps twice as many in flight);
    ``description``: where they run, in words ('cpu (2 threads)', 'cuda:0 (NVIDIA H100
    80GB HBM3)'), recorded as the dataset's device."""

    workers: int
    description: str

    def submit(self, job: Job) -> cf.Future[BatchResult]:
        """Start ``job``; the future's result is its BatchResult (or its exception)."""
        ...

    def close(self, cancel: bool = False) -> None:
        """Release the workers: after every submitted job has run, or, with ``cancel``,
        dropping the jobs not yet started."""
        ...


# what an executor reports of its workers' failures (``faults()``): chunks run again after
# their worker died, workers (Ray actors) dropped for good, nodes gone, and which
NO_FAULTS: dict = {"reruns": 0, "actors_lost": 0, "nodes_lost": 0, "lost_actors": [], "lost_nodes": []}


def executor_faults(executor) -> dict:
    """``executor``'s faults so far (its ``faults()``, on NO_FAULTS's keys), or NO_FAULTS
    where it reports none; a report that fails (a lost connection) is the counts known."""
    report = getattr(executor, "faults", None)
    faults = {k: (list(v) if isinstance(v, list) else v) for k, v in NO_FAULTS.items()}
    if report is not None:
        faults.update({k: v for k, v in report().items() if k in NO_FAULTS})
    # keys in sorted order, as the manifest's JSON holds them: every file's metadata then
    # writes the entry as a download of the whole dataset does
    return dict(sorted(faults.items()))


def any_faults(faults: dict | None) -> bool:
    """Whether an ``executor_faults`` entry records a failure."""
    return bool(faults) and any(faults.get(k) for k in ("reruns", "actors_lost", "nodes_lost"))


def runs_elsewhere(executor) -> bool:
    """Whether an executor (a class or an instance) runs its jobs in processes of their
    own, possibly on other machines, that load the kernels themselves (``REMOTE``)."""
    return bool(getattr(executor, "REMOTE", False))


def executor_names() -> list[str]:
    return list(EXECUTORS)


def executor_class(name: str) -> type:
    if name not in EXECUTORS:
        raise ExecutorError(
            f"executor = {name!r}: not a registered executor; expected one of " + ", ".join(repr(n) for n in EXECUTORS)
        )
    module, _, attr = EXECUTORS[name].partition(":")
    return getattr(importlib.import_module(module), attr)


def _executor_taking(name: str, options: dict) -> type:
    """The class of registered executor ``name``, once ``options`` are all its own
    (its ``OPTIONS``), or an ExecutorError naming the first that is not."""
    cls = executor_class(name)
    allowed = getattr(cls, "OPTIONS", ())
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        expected = ("one of " + ", ".join(allowed)) if allowed else "none"
        raise ExecutorError(
            f"executor {name!r} option {unknown[0]!r}: not an option of this executor; expected {expected}"
        )
    return cls


def check_executor(name: str, options: dict) -> type:
    """The class of registered executor ``name``, once ``options`` are all its own and
    pass its own checks (check_options)."""
    cls = _executor_taking(name, options)
    check = getattr(cls, "check_options", None)
    if check is not None:  # the executor's own checks (a client installed, a cluster answering)
        check(options)
    return cls


def create_executor(
    name: str,
    *,
    devices: list[str],
    workers: int | None,
    capacity: int,
    precision: str,
    tuning: Tuning,
    **options,
) -> Executor:
    """The registered executor ``name``, made with the factory's arguments and its own
    ``options`` (unknown ones are an ExecutorError)."""
    cls = _executor_taking(name, options)
    return cls(devices=devices, workers=workers, capacity=capacity, precision=precision, tuning=tuning, **options)


def warm_kernels(solver: Solver, device: str, model: Model, tuning: Tuning | None = None) -> float:
    """Compile (or load from Warp's kernel cache) the sweep's kernels for ``device`` once,
    before its chunks start: ``model``'s (a layout.Model) and its 2-DOF baseline's
    (Model.baseline: its contact law); returns the seconds it took. Worker processes
    then load them from the cache."""
    from pistonnes.kernels import Tuning, integrator_kernel, wp
    from pistonnes.solver.runner import REALS

    t0 = time.perf_counter()
    real = REALS[solver.precision][0]
    resolved = (tuning or Tuning()).for_device(wp.get_device(device).is_cuda)
    for m in dict.fromkeys((model.baseline, model)):
        wp.load_module(integrator_kernel(real, m, False, resolved, solver.predictor).module, device=device)
    return time.perf_counter() - t0


__all__ = [
    "DEFAULT_EXECUTOR",
    "EXECUTORS",
    "NO_FAULTS",
    "Executor",
    "Job",
    "any_faults",
    "check_executor",
    "create_executor",
    "executor_class",
    "executor_faults",
    "executor_names",
    "runs_elsewhere",
    "warm_kernels",
]
