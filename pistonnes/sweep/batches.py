"""A sweep's chunks as kernel batches: the engine drives of its operating points (built
on first use, the last few kept, several at once in threads) and each chunk's per-design
parameter rows and initial states."""

from __future__ import annotations

import collections

import numpy as np

from pistonnes.config import column_of
from pistonnes.drive.angle_grid import check_trace_speed
from pistonnes.drive.tables import Drive, OperatingPoint, build_drive
from pistonnes.model.layout import Model
from pistonnes.solver.host import available_cores
from pistonnes.solver.runner import Batch, design_row
from pistonnes.solver.starts import chunk_initial, initial_for
from pistonnes.sweep.grid import Chunk, Grid, config_at

DRIVE_CACHE = 32  # drives kept by a sweep (about 28 MB each on the host at the default horizon)


class Drives:
    """Drive tables by drive_id, built on first use, the last few kept."""

    def __init__(self, grid: Grid, pressure_traces, speed_traces):
        self.grid = grid
        self.traces = (pressure_traces, speed_traces)
        self._cache: collections.OrderedDict[int, Drive] = collections.OrderedDict()
        s = grid.base.solver
        self.dt, self.cycles = s.dt, s.max_cycles

    def check_all(self) -> None:
        """Every drive's mean speed against the traces, before anything is written
        (building a drive is the expensive part; checking its speed is not)."""
        pressure, speed = self.traces
        for d in range(self.grid.n_drives):
            rpm = config_at(self.grid, self.grid.drive_values(d)).speed.speed_rpm
            if pressure is not None:
                check_trace_speed(pressure, rpm, "[pressure] trace")
            if speed is not None:
                check_trace_speed(speed, rpm, "[speed] trace")

    def _build(self, drive_id: int) -> Drive:
        cfg = config_at(self.grid, self.grid.drive_values(drive_id))
        return build_drive(OperatingPoint.from_config(cfg, *self.traces), self.dt, self.cycles)

    def get(self, drive_id: int) -> Drive:
        drive = self._cache.get(drive_id)
        if drive is None:
            drive = self._cache[drive_id] = self._build(drive_id)
            if len(self._cache) > DRIVE_CACHE:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(drive_id)
        return drive

    def get_many(self, drive_ids) -> list[Drive]:
        """Drives of several ids, those not cached built in parallel threads (numpy
        releases the GIL in the array work): where scenarios or Sobol points change the
        drive, building them is most of a chunk's host time."""
        missing = [d for d in dict.fromkeys(int(x) for x in drive_ids) if d not in self._cache]
        built = {}
        if len(missing) > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(max_workers=min(len(missing), available_cores())) as pool:
                built = dict(zip(missing, pool.map(self._build, missing), strict=True))
        out = []
        for d in drive_ids:
            d = int(d)
            if d in built and d not in self._cache:
                self._cache[d] = built[d]
                if len(self._cache) > DRIVE_CACHE:
                    self._cache.popitem(last=False)
            out.append(built[d] if d in built else self.get(d))
        return out


MAX_DRIVES_PER_CHUNK = {"cpu": 8, "cuda": DRIVE_CACHE}


def drive_limited(grid: Grid, size: int, kind: str = "cpu") -> int:
    """A default chunk size small enough that a chunk holds at most MAX_DRIVES_PER_CHUNK
    engine drives (about 28 MB each on the host at the default horizon, and its table on
    the device; a CPU sweep has four chunks in flight): where scenarios or Sobol points
    change the drive, consecutive designs may each have their own."""
    limit = MAX_DRIVES_PER_CHUNK[kind]
    if grid.n_drives <= limit:
        return size
    while size > 1 and len(np.unique(grid.chunk(0, min(size, grid.size)).drive_id)) > limit:
        size //= 2
    return max(size, 1)


def build_batch(grid: Grid, chunk: Chunk, drives: Drives, model: Model | None = None) -> Batch:
    """Per-design parameter rows of a chunk (in the layout of the config's absorbers,
    Config.row_model, which the 2-DOF baseline reads too) and the drives of its
    operating points; initial states, where the chunk has them, for ``model`` (default:
    the config's, Config.model), every pendulum started as the first. With ``[solver]
    replicates`` k >= 2 each row is k rows, from the k starts (pistonnes.solver.starts)."""
    layout = grid.base.row_model
    params = np.repeat(design_row(grid.base)[None, :], len(chunk.ids), axis=0)
    for name, values in chunk.values.items():
        if "." not in name:  # a scenario's initial state (gamma0): chunk.initial holds it
            continue
        column = "bore" if name == "engine.bore" else column_of(name)
        if column in layout.P and (name.split(".")[0] in ("piston", "absorber") or name == "engine.bore"):
            params[:, layout.P[column]] = values
    unique, inverse = np.unique(chunk.drive_id, return_inverse=True)
    initial = chunk.initial
    k = grid.base.solver.replicates
    if k > 1:  # replicate r of row i is row i k + r, from start r (pistonnes.solver.starts)
        params = np.repeat(params, k, axis=0)
        inverse = np.repeat(inverse, k)
        initial = chunk_initial(grid, chunk)
    return Batch(
        params=params,
        op_index=inverse.astype(np.int64),
        drives=tuple(drives.get_many(unique)),
        initial=initial_for(model or grid.base.model, initial),
    )
