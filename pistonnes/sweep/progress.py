"""How far a sweep is: the object that ``run_sweep``'s ``progress`` callback receives."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

PHASES = ("baselines", "designs", "maps")


@dataclass(frozen=True)
class SweepProgress:
    """A sweep's state after a chunk (and at the start of each phase).

    phase: "baselines" (the 2-DOF runs, one per operating point), "designs" (the 3-DOF
        runs, one per design) or "maps" (drawing the contour maps).
    designs_done, designs_total: design rows in the dataset, and how many it will hold
        (those of chunks done before a resume included).
    chunks_done, chunks_total: design chunks whose files are in place (the manifest's).
    baselines_done, baselines_total: operating points integrated, and how many there are.
    elapsed_s: seconds since run_sweep was called [s].
    eta_s: seconds left [s], from this run's rate so far (baselines and designs counted
        alike); None until a chunk of this run has finished, and while drawing maps.
    status_counts: design rows so far per status ('ok', 'diverged', ...).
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

    @property
    def fraction(self) -> float:
        """Share of the integrations done, 0 to 1 (baselines and designs alike)."""
        total = self.designs_total + self.baselines_total
        return (self.designs_done + self.baselines_done) / total if total else 1.0


class ProgressClock:
    """Builds SweepProgress objects: keeps the start time and this run's rate of work."""

    def __init__(
        self, designs_total: int, chunks_total: int, baselines_total: int, absorber: bool, t0: float | None = None
    ):
        self.t0 = time.perf_counter() if t0 is None else t0
        self.totals = (designs_total, chunks_total, baselines_total)
        self.absorber = absorber  # without it designs cost nothing: their rows are the baselines'
        self._work_start: tuple[float, int] | None = None

    def _work(self, designs_done: int, baselines_done: int) -> int:
        return baselines_done + (designs_done if self.absorber else 0)

    def start_work(self, designs_done: int, baselines_done: int) -> None:
        """The integrations of this run begin now, with this much done before it."""
        self._work_start = (time.perf_counter(), self._work(designs_done, baselines_done))

    def __call__(
        self, phase: str, designs_done: int, chunks_done: int, baselines_done: int, status_counts: dict
    ) -> SweepProgress:
        now = time.perf_counter()
        designs_total, chunks_total, baselines_total = self.totals
        eta = None
        if phase != "maps" and self._work_start is not None:
            t_start, work_start = self._work_start
            work = self._work(designs_done, baselines_done)
            left = self._work(designs_total, baselines_total) - work
            if left <= 0:
                eta = 0.0
            elif work > work_start and now > t_start:
                eta = left * (now - t_start) / (work - work_start)
                eta = eta if math.isfinite(eta) else None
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
        )
