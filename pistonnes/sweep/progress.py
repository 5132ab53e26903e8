"""How far a sweep is: the object that ``run_sweep``'s ``progress`` callback receives,
and the clock that estimates the time left.

The time left is the work left over a rate. Work is counted in nominal design-steps: a
design or a baseline integrates at least warmup_cycles + eval_cycles engine cycles of
120 / (speed_rpm dt) steps each (a cycle is 720 deg), a 2-DOF baseline step costing
BASELINE_STEP_COST of a 3-DOF design step. Until this run has finished a chunk on every
worker, the rate is a nominal one for the device (NOMINAL_STEPS_S), so the very first
report carries an estimate (``eta_measured`` False); from then on it is the rate this
run measured, which also absorbs the cycles a warm-up takes beyond its minimum.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

PHASES = ("baselines", "designs", "maps")
# 3-DOF design-steps/s of one worker, float64 at the default tolerance: a CPU core (1.84e7
# for random designs on an idle core in benchmarks/RESULTS.md; 5.4e6-5.6e6 for 128 paper
# designs on one core of this project's shared 2-core machine under load, the value
# taken) and a CUDA device (2.8e10 on an H100 at 262,144 designs, RESULTS.md). A rough
# prior, replaced by the measured rate after the first chunks.
NOMINAL_STEPS_S = {"cpu": 5.0e6, "cuda": 2.0e10}
# a 2-DOF baseline step against a 3-DOF design step: 0.43 s against 0.62 s and 0.49 s
# against 0.66 s for the same 128 designs on one CPU core
BASELINE_STEP_COST = 0.7


@dataclass(frozen=True)
class SweepProgress:
    """A sweep's state after a chunk (and at the start of each phase).

    phase: "baselines" (the 2-DOF runs, one per operating point), "designs" (the 3-DOF
        runs, one per design) or "maps" (drawing the maps).
    designs_done, designs_total: design rows in the dataset, and how many it will hold
        (those of chunks done before a resume included).
    chunks_done, chunks_total: design chunks whose files are in place (the manifest's).
    baselines_done, baselines_total: operating points integrated, and how many there are.
    elapsed_s: seconds since run_sweep was called [s].
    eta_s: seconds left until the dataset is complete [s], the maps not included (None
        while drawing them): from a nominal rate for the device until this run has
        measured its own (``eta_measured``), so there is one from the first report.
    status_counts: design rows so far per status ('ok', 'diverged', ...).
    eta_measured: whether eta_s comes from this run's measured rate (False: an estimate
        from the nominal rate).
    rate_designs_s: designs integrated and written per second by this run, from the
        start of its designs phase to its last design chunk [1/s] (None before the first).
    """

    phase: str
    designs_done: int
    designs_total: int
    chunks_done: int
    chunks_total: int
    baselines_done: int
    baselines_total: int
    elapsed_s: float
    eta_s: float | None
    status_counts: dict[str, int] = field(default_factory=dict)
    eta_measured: bool = False
    rate_designs_s: float | None = None

    @property
    def fraction(self) -> float:
        """Share of the designs in the dataset, 0 to 1."""
        return self.designs_done / self.designs_total if self.designs_total else 1.0


@dataclass(frozen=True)
class Work:
    """A sweep's nominal work [design-steps]: a design's and a baseline's at 1 rpm (the
    work at speed N is this over N), and the totals."""

    per_design: float
    per_baseline: float
    designs_total: float
    baselines_total: float

    @classmethod
    def of(cls, solver, absorber: bool, n_designs: int, n_ops: int, mean_inverse_rpm: float) -> Work:
        """``mean_inverse_rpm``: the mean of 1 / speed_rpm over the designs (and over the
        operating points: both spread evenly over the speeds). Without the absorber a
        design costs nothing: its rows are its baseline's. Each of ``[solver] replicates``
        is a run of its own."""
        steps = solver.replicates * (solver.warmup_cycles + solver.eval_cycles) * 120.0 / solver.dt
        per_design = steps if absorber else 0.0
        per_baseline = steps * BASELINE_STEP_COST
        return cls(
            per_design, per_baseline, per_design * mean_inverse_rpm * n_designs, per_baseline * mean_inverse_rpm * n_ops
        )


SPEED = "speed.speed_rpm"


def mean_inverse_rpm(grid) -> float:
    """The mean of 1 / speed_rpm over the designs (a design's steps per cycle go as
    1 / speed; every speed of a grid axis has as many designs)."""
    axis = next((a for a in grid.grid_axes if a.name == SPEED), None)
    if axis is None:
        return 1.0 / grid.base.speed.speed_rpm
    return float(np.mean(1.0 / axis.values))


def inverse_rpm_sum(grid, chunk) -> float:
    """The sum of 1 / speed_rpm over a chunk's designs or operating points."""
    speeds = chunk.values.get(SPEED)
    if speeds is None:
        return len(chunk.ids) / grid.base.speed.speed_rpm
    return float(np.sum(1.0 / np.asarray(speeds, dtype=float)))


class ProgressClock:
    """Builds SweepProgress objects: keeps the start time, the work done and this run's
    rate. ``nominal_steps_s``: the rate of the whole executor assumed until ``workers``
    chunks of this run have finished [design-steps/s]."""

    def __init__(
        self,
        designs_total: int,
        chunks_total: int,
        baselines_total: int,
        work: Work,
        nominal_steps_s: float,
        workers: int = 1,
        t0: float | None = None,
    ):
        self.t0 = time.perf_counter() if t0 is None else t0
        self.totals = (designs_total, chunks_total, baselines_total)
        self.work, self.nominal, self.workers = work, nominal_steps_s, max(1, workers)
        self._start: tuple[float, float] | None = None  # (when, work left then)
        self._done = 0.0  # work done by this run
        self._chunks = 0
        self._designs: tuple[float, float, int] | None = None  # designs phase start, last chunk, designs

    def start_work(self, designs_done: int, baselines_done: bool) -> None:
        """This run's integrations begin now, with ``designs_done`` rows (and the
        baselines, if ``baselines_done``) computed before it."""
        total = self.totals[0]
        before = self.work.designs_total * (designs_done / total if total else 0.0)
        before += self.work.baselines_total if baselines_done else 0.0
        self._start = (time.perf_counter(), self.work.designs_total + self.work.baselines_total - before)

    def start_designs(self) -> None:
        now = time.perf_counter()
        self._designs = (now, now, 0)

    def chunk_done(self, work: float, designs: int = 0) -> None:
        """A chunk of this run is in place: ``work`` [design-steps], ``designs`` rows."""
        self._done += work
        self._chunks += 1
        if designs and self._designs is not None:
            self._designs = (self._designs[0], time.perf_counter(), self._designs[2] + designs)

    def __call__(
        self, phase: str, designs_done: int, chunks_done: int, baselines_done: int, status_counts: dict
    ) -> SweepProgress:
        now = time.perf_counter()
        designs_total, chunks_total, baselines_total = self.totals
        eta, measured = self._eta(now, phase)
        rate = None
        if self._designs is not None and self._designs[2] and self._designs[1] > self._designs[0]:
            start, last, designs = self._designs
            rate = designs / (last - start)  # up to the last chunk: not diluted by the maps
        return SweepProgress(
            phase=phase,
            designs_done=designs_done,
            designs_total=designs_total,
            chunks_done=chunks_done,
            chunks_total=chunks_total,
            baselines_done=baselines_done,
            baselines_total=baselines_total,
            elapsed_s=now - self.t0,
            eta_s=eta,
            status_counts=dict(status_counts),
            eta_measured=measured,
            rate_designs_s=rate,
        )

    def _eta(self, now: float, phase: str) -> tuple[float | None, bool]:
        if phase == "maps":
            return None, False
        if self._start is None:  # before the integrations: all of it at the nominal rate
            return (self.work.designs_total + self.work.baselines_total) / self.nominal, False
        started, left_at_start = self._start
        left = left_at_start - self._done
        if left <= 0:
            return 0.0, self._chunks > 0
        if self._chunks >= self.workers and self._done > 0 and now > started:
            eta = left * (now - started) / self._done
            if math.isfinite(eta):
                return eta, True
        # the nominal time counting down, but no less than the time taken so far scaled
        # by the share left (a run slower than the nominal rate)
        elapsed = now - started
        return max(left_at_start / self.nominal - elapsed, elapsed * left / left_at_start), False
