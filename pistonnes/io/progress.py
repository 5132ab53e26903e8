"""A one-line progress bar for terminals: designs done, designs/s, time left."""

from __future__ import annotations

import sys
import time


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}"


class Progress:
    """Call with (done, total); redraws at most ten times a second on a terminal and
    prints nothing elsewhere (CI logs get the final summary only)."""

    def __init__(self, stream=None, enabled: bool | None = None, label: str = "designs"):
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.label = label
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._first: tuple[float, int] | None = None
        self._drawn = False

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self._first is None:
            self._first = (now, done)
        if done < total and now - self._last < 0.1:
            return
        self._last = now
        t_first, d_first = self._first
        rate = (done - d_first) / (now - t_first) if now > t_first and done > d_first else 0.0
        eta = (total - done) / rate if rate > 0 else float("nan")
        width = 28
        filled = int(width * done / total) if total else width
        bar = "#" * filled + "-" * (width - filled)
        eta_text = _clock(eta) if eta == eta else "?"
        self.stream.write(f"\r[{bar}] {done:,}/{total:,} {self.label}  {rate:,.0f}/s  ETA {eta_text}  ")
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
