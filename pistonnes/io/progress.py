"""A one-line progress display for terminals, fed by run_sweep's progress callback."""

from __future__ import annotations

import sys
import time


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}"


class Progress:
    """Call with a SweepProgress (pistonnes.sweep.progress); redraws at most ten times a
    second on a terminal, and at each change of phase, and prints nothing elsewhere (CI
    logs get the final summary only)."""

    def __init__(self, stream=None, enabled: bool | None = None):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self._last = 0.0
        self._phase = None
        self._drawn = False

    def line(self, p) -> str:
        """The display of one SweepProgress: bar over all integrations, the phase's
        count, time left."""
        width = 28
        filled = int(round(width * p.fraction))
        bar = "#" * filled + "-" * (width - filled)
        if p.phase == "baselines":
            count = f"{p.baselines_done:,}/{p.baselines_total:,} baselines"
        elif p.phase == "designs":
            count = f"{p.designs_done:,}/{p.designs_total:,} designs"
        else:
            count = "drawing maps"
        eta = f"ETA {_clock(p.eta_s)}" if p.eta_s is not None else "ETA ?"
        return f"[{bar}] {count}  {_clock(p.elapsed_s)} elapsed  {eta}  "

    def __call__(self, p) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if p.phase == self._phase and p.fraction < 1.0 and now - self._last < 0.1:
            return
        self._last, self._phase = now, p.phase
        self.stream.write("\r" + self.line(p))
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
