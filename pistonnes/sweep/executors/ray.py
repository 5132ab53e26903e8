"""``ray``: chunks run by long-lived Ray actors, one per GPU or per CPU of a cluster.

Each actor is a worker process that Ray places on a node of the cluster. It imports Warp
itself, after Ray has set its ``CUDA_VISIBLE_DEVICES``, so a GPU actor (``num_gpus=1``)
sees and makes a context on its own GPU only (it is ``cuda:0`` there). It loads the
kernels once, on its first chunk, and keeps its workspace from one chunk to the next. A
CPU actor takes ``actor_cpus`` CPUs (default 1) and runs that many chunks at once, each
in a thread of its own (Warp releases the GIL in a CPU launch); on 2 cores one two-CPU
actor ran no faster than two one-CPU actors (benchmarks/RESULTS.md), and one-CPU actors
lose one chunk, not several, when a process dies.

Chunk results travel back to the driver (the process that called run_sweep), which alone
writes the dataset and the manifest: the nodes need no shared filesystem. What is in
Ray's object store at a time is bounded: a job goes to an actor only when it has a free
slot, and a result is copied out of the store and its reference dropped as soon as it
arrives, so the store holds at most one job and one result per slot (docs/cluster.md
gives the sizes); the sweep keeps at most twice the slots' jobs in flight, the rest wait
in the driver.

Faults: an actor whose process dies (SIGKILL, its node lost, ``ray.kill``) fails its
chunk, which goes back to the front of the queue and runs on the next free actor; the
driver writes a chunk only once its result is in hand, so nothing is lost or written
twice. Ray restarts a dead actor up to ``max_restarts`` times (default 2); one killed
for good, or out of restarts, is dropped. When no actor is left, every chunk not yet done
fails with ``WorkersLost`` and the sweep ends, its folder resumable.

Kept warm (``keep_s`` > 0, ``--keep-actors SECONDS``): the actors are named, detached
from the driver (``lifetime="detached"``) and left running when the sweep ends; the next
sweep that asks for the same kind of actor (same pistonnes code, device kind, CPUs and
tuning) takes them over with their CUDA context, kernels and workspaces, instead of
starting processes anew (about 2 s a sweep on a GPU node, benchmarks/RESULTS.md). An actor
ends itself once it has had no chunk for ``keep_s`` seconds, so a cluster's GPUs are not
held for ever, even where its driver died. Default 0: the actors end with the sweep. With
a local Ray instance (no address) they end with it all the same.

Connection: ``address`` (HOST:PORT of the head's GCS, or ray://HOST:PORT for Ray Client),
else ``RAY_ADDRESS``, else a local Ray instance, started here and stopped on close.
Ray connected already in this process (a service that called ``ray.init``) is used as it
is and left connected.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import contextlib
import functools
import hashlib
import logging
import os
import socket
import sys
import threading
import time
from dataclasses import dataclass, field

from pistonnes.errors import ExecutorError, WorkersLost
from pistonnes.solver.host import available_cores, descendants, end_with_this_process
from pistonnes.sweep.executors import Job

NAME = "ray"
CONNECT_PROBE_S = 5.0  # for the head's port to answer before anything is written
ACTOR_START_S = 180.0  # for every actor to start (import Warp, place on a node)
ACTOR_RESTART_S = 180.0  # for a restarting actor to answer again before it is dropped
JOB_ATTEMPTS = 3  # a chunk whose actor died this many times fails (it may be the cause)
WAIT_S = 0.2  # the dispatcher's poll of running chunks
POOL_NAMESPACE = "pistonnes"  # Ray namespace of the actors kept warm between sweeps


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise ExecutorError(
            f"executor 'ray': Ray is not installed here ({exc}); expected pip install -e '.[ray]' (requirements.lock pins it)"
        ) from None
    return ray


def _address(options: dict) -> tuple[str | None, str]:
    """(address, where it came from) of the cluster to join; None: start a local instance."""
    if options.get("address"):
        return str(options["address"]), "address"
    if os.environ.get("RAY_ADDRESS"):
        return os.environ["RAY_ADDRESS"], "RAY_ADDRESS"
    return None, ""


def _host_port(address: str, source: str) -> tuple[str, int]:
    text = address.split("://", 1)[1] if "://" in address else address
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ExecutorError(
            f"executor 'ray' {source} = {address!r}: expected HOST:PORT of a Ray cluster's head (ray start --head prints it)"
        )
    return host.strip("[]"), int(port)


def _positive_int(options: dict, key: str, default: int, minimum: int) -> int:
    value = options.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ExecutorError(f"executor 'ray' option {key} = {value!r}: expected an integer >= {minimum}")
    return value


def _seconds(options: dict, key: str, default: float) -> float:
    value = options.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value < float("inf"):
        raise ExecutorError(f"executor 'ray' option {key} = {value!r}: expected a number of seconds >= 0")
    return float(value)


@functools.cache
def _code_digest() -> str:
    """SHA-256 of this pistonnes' Python sources and version: actors kept warm by one
    version of the code are never taken over by another."""
    from pistonnes import __version__

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    digest = hashlib.sha256(f"{__version__} {sys.version}".encode())
    for folder, dirs, files in sorted(os.walk(root)):
        dirs.sort()
        for name in sorted(f for f in files if f.endswith(".py")):
            path = os.path.join(folder, name)
            digest.update(os.path.relpath(path, root).encode())
            with open(path, "rb") as f:
                digest.update(f.read())
    return digest.hexdigest()


def pool_name(kind: str, actor_cpus: int, tuning, index: int) -> str:
    """The name of the ``index``-th actor kept warm for sweeps of this device kind, CPUs
    per actor and tuning, by this code."""
    key = hashlib.sha256(f"{_code_digest()} {kind} {actor_cpus} {tuning!r}".encode()).hexdigest()[:16]
    return f"pistonnes-{kind}-{key}-{index}"


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if len(lines) > 1 and lines[-1].startswith(type(exc).__name__) else lines[0]


class _ChunkWorker:
    """The body of one Ray actor: integrates jobs on its device, with its own Warp
    context, kernels loaded once and a workspace per thread kept across chunks."""

    def __init__(self, device_kind: str, tuning, capacity: int, precision: str, keep_s: float = 0.0):
        import warp as wp

        wp.config.quiet = True
        wp.init()  # here, after Ray has set CUDA_VISIBLE_DEVICES to this actor's GPU
        self.device = "cuda:0" if device_kind == "cuda" else "cpu"
        self.tuning, self.capacity, self.precision = tuning, capacity, precision
        self._local = threading.local()
        self.chunks = self.workspaces = 0  # chunks run and workspaces made by this process
        self._idle = threading.Condition()
        self._busy, self._last, self.keep_s = 0, time.monotonic(), float(keep_s)
        if self.keep_s > 0:
            threading.Thread(target=self._end_when_idle, name="pistonnes-keep", daemon=True).start()

    def where(self) -> dict:
        import ray

        from pistonnes.solver.devices import device_description

        self._touch()
        name = device_description(self.device)
        node = ray.get_runtime_context().get_node_id()
        return {"node": node, "pid": os.getpid(), "device": name, "chunks": self.chunks, "workspaces": self.workspaces}

    def warm(self, solver, model, keep_s: float = 0.0) -> float:
        """Load the sweep's kernels on this actor's device (compiled once into this
        node's Warp cache); the seconds it took, about none once loaded. A kept actor
        takes the latest sweep's ``keep_s`` [s]."""
        from pistonnes.sweep.executors import warm_kernels

        if keep_s > 0 and self.keep_s > 0:
            self.keep_s = float(keep_s)
        with self._using():
            return warm_kernels(solver, self.device, model, self.tuning)

    def run(self, job: Job):
        from pistonnes.solver.runner import Workspace
        from pistonnes.sweep.executors.local import run_job

        with self._using():
            ws = getattr(self._local, "workspace", None)
            fits = ws is not None and ws.capacity >= job.batch.size and ws.serves(job.model)
            if not fits or ws.precision != job.solver.precision:
                ws = self._local.workspace = Workspace(
                    max(self.capacity, job.batch.size), self.device, job.solver.precision, model=job.model
                )
                self.workspaces += 1
            result = run_job(job, self.device, self.tuning, ws)
            self.chunks += 1
            return result

    # ------------------------------------------------- kept warm between sweeps (keep_s)

    def _touch(self) -> None:
        with self._idle:
            self._last = time.monotonic()

    @contextlib.contextmanager
    def _using(self):
        with self._idle:
            self._busy += 1
        try:
            yield
        finally:
            with self._idle:
                self._busy -= 1
                self._last = time.monotonic()

    def _end_when_idle(self) -> None:
        """A kept actor's watch: once it has run nothing for keep_s seconds, it ends
        itself for good (no restart), freeing its GPU or CPUs."""
        import ray

        while True:
            time.sleep(min(1.0, self.keep_s / 4))
            with self._idle:
                if self._busy or time.monotonic() - self._last < self.keep_s:
                    continue
            ray.kill(ray.get_runtime_context().current_actor, no_restart=True)
            return


@dataclass
class _Actor:
    handle: object
    slots: int
    node: str = ""
    pid: int = 0
    device: str = ""
    running: int = 0
    started: float = 0.0  # when it was last given a chunk (time.monotonic)
    probe: object = None  # a ping after a lost chunk: the actor is restarting or dead
    probe_since: float = 0.0


@dataclass
class _Item:
    job: Job
    future: cf.Future
    attempts: int = 0


@dataclass
class _Counters:
    """What happened to the chunks (read by tests and benchmarks)."""

    reruns: int = 0  # chunks run again after their actor died
    actors_lost: int = 0  # actors dropped for good
    nodes: set = field(default_factory=set)  # nodes whose actors ran a chunk
    fault_nodes: set = field(default_factory=set)  # nodes where an actor died or was dropped
    lost_actors: list = field(default_factory=list)  # the dropped ones, in words


class RayExecutor:
    """Ray actors: one per GPU of the cluster (``num_gpus=1``), or, on the CPU, one per
    ``actor_cpus`` CPUs (``workers`` actors if given), with retries of lost chunks."""

    OPTIONS: tuple[str, ...] = ("address", "actor_cpus", "max_restarts", "keep_s")
    REMOTE = True  # actors load the kernels on their own nodes (executors.runs_elsewhere)

    @classmethod
    def check_options(cls, options: dict) -> None:
        """Before the folder is touched: Ray is installed, the options read, and the
        cluster to join answers on its port."""
        _import_ray()
        _positive_int(options, "actor_cpus", 1, 1)
        _positive_int(options, "max_restarts", 2, 0)
        _seconds(options, "keep_s", 0.0)
        address, source = _address(options)
        if address is None or address in ("local", "auto"):
            return
        host, port = _host_port(address, source)
        try:
            socket.create_connection((host, port), timeout=CONNECT_PROBE_S).close()
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            raise ExecutorError(
                f"executor 'ray' {source} = {address!r}: no Ray cluster answers there ({reason}); expected the HOST:PORT of a running cluster's head"
            ) from None

    def __init__(
        self,
        *,
        devices: list[str],
        workers: int | None,
        capacity: int,
        precision: str,
        tuning,
        address: str | None = None,
        actor_cpus: int = 1,
        max_restarts: int = 2,
        keep_s: float = 0.0,
    ):
        options = {"address": address, "actor_cpus": actor_cpus, "max_restarts": max_restarts, "keep_s": keep_s}
        self.check_options({k: v for k, v in options.items() if v is not None})
        ray = self._ray = _import_ray()
        self.kind = "cuda" if devices[0].startswith("cuda") else "cpu"
        self.counters = _Counters()
        self._cond = threading.Condition()
        self._queue: collections.deque[_Item] = collections.deque()
        self._inflight: dict = {}  # ObjectRef -> (_Actor, _Item)
        self._closing = False
        self._lost_reason = ""
        self.keep_s = float(keep_s)
        self.address, source = _address(options)
        self._owns_connection = self._connect(ray, self.address, source, workers, actor_cpus)
        self._reaper = None
        try:
            self.actors = self._start_actors(ray, workers, capacity, precision, tuning, actor_cpus, max_restarts)
            if self._owns_connection and (self.address is None or self.address == "local"):
                # Ray ends its GCS, raylet and workers with this process, not the raylet's
                # agents (seen with Ray 2.61): a watcher ends every process of this Ray
                # instance once this one has ended, however it ends
                self._reaper = end_with_this_process(descendants(os.getpid()))
        except BaseException:
            self._disconnect()
            raise
        self.workers = sum(a.slots for a in self.actors)
        self._thread = threading.Thread(target=self._dispatch, name="pistonnes-ray", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------- connection, actors

    def _connect(self, ray, address, source, workers, actor_cpus) -> bool:
        """Join the cluster (or start a local instance); False where this process was
        connected already (the caller's connection, left open on close)."""
        if ray.is_initialized():
            return False
        quiet = dict(logging_level=logging.WARNING, log_to_driver=False)
        try:
            if address is None or address == "local":
                # this machine's cores, or more where --workers asks for more (as the
                # local executor's threads may outnumber the cores)
                cpus = max(available_cores(), (workers or 0) * actor_cpus) if self.kind == "cpu" else None
                ray.init(address="local", num_cpus=cpus, include_dashboard=False, **quiet)
            else:
                ray.init(address=address, **quiet)
        except Exception as exc:
            where = f"{source} = {address!r}" if address else "a local Ray instance"
            raise ExecutorError(
                f"executor 'ray' could not connect ({where}): {_first_line(exc)}; expected a running cluster this machine may join (docs/cluster.md)"
            ) from None
        return True

    def _disconnect(self) -> None:
        if self._owns_connection and self._ray.is_initialized():
            self._ray.shutdown()
        if getattr(self, "_reaper", None) is not None:  # its processes ended with the shutdown
            self._reaper.terminate()
            self._reaper.wait()
            self._reaper = None

    def _start_actors(self, ray, workers, capacity, precision, tuning, actor_cpus, max_restarts) -> list[_Actor]:
        nodes = [n for n in ray.nodes() if n.get("Alive")]
        per_node = "GPU" if self.kind == "cuda" else "CPU"
        take = 1 if self.kind == "cuda" else actor_cpus
        fits = sum(int(n.get("Resources", {}).get(per_node, 0) // take) for n in nodes)
        wanted = workers or fits
        if fits == 0 or wanted > fits:
            have = sum(n.get("Resources", {}).get(per_node, 0) for n in nodes)
            unit = "GPU" if self.kind == "cuda" else f"{actor_cpus} CPU{'s' if actor_cpus > 1 else ''}"
            raise ExecutorError(
                f"executor 'ray': {wanted or 1} actor(s) of {unit} each do not fit the cluster ({len(nodes)} node(s), {have:g} {per_node}s in all); expected at most {fits} (--workers) or a node with more {per_node}s"
            )
        resources = dict(num_gpus=1, num_cpus=1) if self.kind == "cuda" else dict(num_cpus=actor_cpus)
        slots = 1 if self.kind == "cuda" else actor_cpus
        cls = ray.remote(_ChunkWorker)
        options = dict(**resources, max_restarts=max_restarts, max_task_retries=0, max_concurrency=slots)

        def start(i: int):
            if self.keep_s <= 0:
                return cls.options(**options).remote(self.kind, tuning, capacity, precision)
            name = pool_name(self.kind, actor_cpus, tuning, i)
            kept = dict(name=name, namespace=POOL_NAMESPACE, lifetime="detached", get_if_exists=True)
            return cls.options(**options, **kept).remote(self.kind, tuning, capacity, precision, self.keep_s)

        actors = [_Actor(start(i), slots) for i in range(wanted)]
        try:
            try:
                places = ray.get([a.handle.where.remote() for a in actors], timeout=ACTOR_START_S)
            except ray.exceptions.RayActorError:
                if self.keep_s <= 0:
                    raise
                # a kept actor that ended itself (its keep_s over) as this sweep took it
                # over: its name is free again, so the same call starts a new one
                time.sleep(1.0)
                actors = [_Actor(start(i), slots) for i in range(wanted)]
                places = ray.get([a.handle.where.remote() for a in actors], timeout=ACTOR_START_S)
        except Exception as exc:
            for a in actors:
                ray.kill(a.handle)
            if isinstance(exc, ray.exceptions.GetTimeoutError):
                reason = f"not every actor started within {ACTOR_START_S:g} s"
            else:
                reason = f"an actor failed to start: {_first_line(exc)}"
            raise ExecutorError(
                f"executor 'ray': {reason}; expected pistonnes and its dependencies installed on every node (docs/cluster.md)"
            ) from None
        for a, place in zip(actors, places, strict=True):
            a.node, a.pid, a.device = place["node"], place["pid"], place["device"]
        return actors

    # ------------------------------------------------------------------- the protocol

    def submit(self, job: Job) -> cf.Future:
        future: cf.Future = cf.Future()
        with self._cond:
            if self._lost_reason:
                future.set_exception(WorkersLost(NAME, self._lost_reason))
            elif self._closing:
                future.set_exception(ExecutorError("executor 'ray' is closed: expected a job before close()"))
            else:
                self._queue.append(_Item(job, future))
                self._cond.notify_all()
        return future

    def close(self, cancel: bool = False) -> None:
        """After every submitted job has run (or, with ``cancel``, dropping those not
        started and abandoning those running), end the actors and the connection."""
        with self._cond:
            self._closing = True
            if cancel:
                self._fail_all(None)
            self._cond.notify_all()
        self._thread.join()
        for a in self.actors if self.keep_s <= 0 else ():  # kept ones end when idle for keep_s
            try:
                self._ray.kill(a.handle)
            except Exception:  # already gone with its node
                pass
        self._disconnect()

    def warm_kernels(self, solver, model) -> float:
        """Every actor loads the sweep's kernels (the 2-DOF baseline's and ``model``'s)
        on its device, at once; the longest of their times [s]."""
        ray = self._ray
        try:
            times = ray.get(
                [a.handle.warm.remote(solver, model, self.keep_s) for a in self._live()], timeout=ACTOR_START_S
            )
        except Exception as exc:
            raise ExecutorError(
                f"executor 'ray': an actor could not load the kernels: {_first_line(exc)}; expected pistonnes and its dependencies installed on every node (docs/cluster.md)"
            ) from None
        return max(times, default=0.0)

    @property
    def description(self) -> str:
        actors = [a for a in self.actors]
        n, nodes = len(actors), len({a.node for a in actors})
        where = f"on {nodes} node{'s' if nodes > 1 else ''}"
        if self.kind == "cuda":
            names = sorted({a.device.partition(" (")[2].rstrip(")") or a.device for a in actors})
            return f"cuda ({n} Ray actor{'s' if n > 1 else ''} of 1 GPU {where}: {', '.join(names)})"
        cpus = actors[0].slots if actors else 1
        return f"cpu ({n} Ray actor{'s' if n > 1 else ''} of {cpus} CPU{'s' if cpus > 1 else ''} {where})"

    def faults(self) -> dict:
        """Chunks rerun, actors dropped, and the nodes where an actor failed that the
        cluster no longer lists alive (asked of Ray only once a fault happened), for
        executors.executor_faults."""
        with self._cond:
            c = self.counters
            suspects, lost_actors = set(c.fault_nodes), list(c.lost_actors)
            reruns, actors_lost = c.reruns, c.actors_lost
        gone = sorted(suspects - self._alive_nodes()) if suspects else []
        return {
            "reruns": reruns,
            "actors_lost": actors_lost,
            "nodes_lost": len(gone),
            "lost_actors": lost_actors,
            "lost_nodes": [n[:12] for n in gone],
        }

    def _alive_nodes(self) -> set:
        try:
            return {n.get("NodeID") for n in self._ray.nodes() if n.get("Alive")}
        except Exception:  # the connection lost too: no node can be said gone
            return set(self.counters.fault_nodes)

    def busy_actors(self) -> list[int]:
        """Indices of the actors running a chunk now, the one given a chunk last first."""
        with self._cond:
            busy = [i for i, a in enumerate(self.actors) if a.running and a.handle is not None]
            return sorted(busy, key=lambda i: -self.actors[i].started)

    # ----------------------------------------------------------------- the dispatcher

    def _live(self) -> list[_Actor]:
        return [a for a in self.actors if a.handle is not None]

    def _dispatch(self) -> None:
        try:
            self._dispatch_loop()
        except Exception as exc:  # the connection lost, say: no chunk may wait forever
            with self._cond:
                self._fail_all(f"its dispatcher stopped ({_first_line(exc)})")

    def _dispatch_loop(self) -> None:
        ray = self._ray
        while True:
            with self._cond:
                self._assign()
                if self._closing and not self._queue and not self._inflight:
                    return
                if not self._inflight and not any(a.probe for a in self._live()):
                    self._cond.wait(WAIT_S)
                    continue
                refs = list(self._inflight)
                probes = {a.probe: a for a in self._live() if a.probe is not None}
            ready, _ = ray.wait(refs + list(probes), num_returns=1, timeout=WAIT_S)
            for ref in ready:
                if ref in probes:
                    self._probed(probes[ref], ref)
                else:
                    self._collect(ref)
            self._expire_probes()

    def _assign(self) -> None:
        """Send queued jobs to live actors with a free slot (lock held)."""
        for actor in self._live():
            while actor.probe is None and actor.running < actor.slots and self._queue:
                item = self._queue.popleft()
                if item.attempts == 0 and not item.future.set_running_or_notify_cancel():
                    continue  # cancelled while it waited
                ref = actor.handle.run.remote(item.job)
                actor.running += 1
                actor.started = time.monotonic()
                self._inflight[ref] = (actor, item)

    def _collect(self, ref) -> None:
        ray = self._ray
        with self._cond:
            entry = self._inflight.pop(ref, None)
            if entry is None:  # failed or abandoned meanwhile (_fail_all)
                return
            actor, item = entry
            actor.running -= 1
        try:
            result = _owned(ray.get(ref))
        except ray.exceptions.RayActorError:
            self._lost(actor, item)
            return
        except ray.exceptions.RayTaskError as exc:  # the job raised: no rerun can help
            cause = exc.as_instanceof_cause()
            item.future.set_exception(cause.cause if hasattr(cause, "cause") else cause)
            return
        except Exception as exc:
            item.future.set_exception(exc)
            return
        finally:
            del ref  # the result's object may leave the store
        if actor.handle is not None:
            self.counters.nodes.add(actor.node)
        item.future.set_result(result)

    def _lost(self, actor: _Actor, item: _Item) -> None:
        """A chunk's actor died: the chunk goes back to the front of the queue; the
        actor is asked whether it came back (restarted) before it gets another."""
        with self._cond:
            item.attempts += 1
            if item.attempts >= JOB_ATTEMPTS:
                item.future.set_exception(
                    WorkersLost(
                        NAME, f"a chunk lost its actor {item.attempts} times (it may kill the process running it)"
                    )
                )
            else:
                self.counters.reruns += 1
                self._queue.appendleft(item)
            self.counters.fault_nodes.add(actor.node)
            if actor.handle is not None and actor.probe is None:
                actor.probe, actor.probe_since = actor.handle.where.remote(), time.monotonic()
            if not self._live():  # the chunk's actor was the last, and was dropped already
                self._fail_all(self._everyone_lost())
            self._cond.notify_all()

    def _probed(self, actor: _Actor, ref) -> None:
        ray = self._ray
        try:
            place = ray.get(ref)
        except ray.exceptions.ActorUnavailableError:  # restarting: ask again (until ACTOR_RESTART_S)
            with self._cond:
                if actor.handle is not None:
                    actor.probe = actor.handle.where.remote()
            time.sleep(WAIT_S)
            return
        except Exception:  # dead for good (ActorDiedError), or not answering sensibly
            self._drop(actor)
            return
        with self._cond:
            actor.probe, actor.pid, actor.node = None, place["pid"], place["node"]
            self._cond.notify_all()

    def _expire_probes(self) -> None:
        now = time.monotonic()
        for actor in self._live():
            if actor.probe is not None and now - actor.probe_since > ACTOR_RESTART_S:
                self._drop(actor)

    def _drop(self, actor: _Actor) -> None:
        """An actor that will not come back: forget it; with none left, fail every
        chunk not done (lock taken here)."""
        with self._cond:
            if actor.handle is None:
                return
            try:
                self._ray.kill(actor.handle)
            except Exception:
                pass
            actor.handle, actor.probe = None, None
            self.counters.actors_lost += 1
            self.counters.fault_nodes.add(actor.node)
            index = next(i for i, a in enumerate(self.actors) if a is actor)
            self.counters.lost_actors.append(f"actor {index} (pid {actor.pid} on node {actor.node[:12]})")
            if not self._live():
                self._fail_all(self._everyone_lost())
            self._cond.notify_all()

    def _everyone_lost(self) -> str:
        n = len(self.actors)
        return f"every Ray actor was lost ({n} of {n}, restarts used up)"

    def _fail_all(self, reason: str | None) -> None:
        """Fail (reason) or cancel (None) every queued and running chunk (lock held)."""
        if reason:
            self._lost_reason = reason
        error = WorkersLost(NAME, reason) if reason else None
        while self._queue:
            item = self._queue.popleft()
            if error is not None and (item.attempts or item.future.set_running_or_notify_cancel()):
                item.future.set_exception(error)
            elif error is None and not item.future.cancel():
                item.future.set_exception(ExecutorError("executor 'ray' was closed before this chunk ran"))
        for _actor, item in self._inflight.values():
            if not item.future.done():
                item.future.set_exception(error or ExecutorError("executor 'ray' was closed while this chunk ran"))
        self._inflight.clear()


def _owned(result):
    """A BatchResult whose arrays are copies in this process, not views of Ray's object
    store (which would keep the object there until the result is dropped)."""
    import numpy as np

    for name in ("stats", "flags", "history", "series"):
        value = getattr(result, name, None)
        if isinstance(value, np.ndarray):
            setattr(result, name, np.array(value, copy=True))
    return result
