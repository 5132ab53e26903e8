"""The command line's progress display, fed by run_sweep's progress callback.

It counts designs (the rows of the dataset), names the phase (baselines, designs, maps)
and shows the time left from the start (an estimate from a nominal rate, marked ``~``,
until this run has measured its own; pistonnes.sweep.progress; ``--:--`` where that
estimate rounds to nothing or has run out before the rate is measured). On a terminal
it is one line redrawn in place (at most ten times a second, and every half second so
that the clock runs between chunks), as wide as the terminal allows: the rate, the bar
and the clocks give way before the phase, the percent done and "stopping" (FIT_STEPS);
elsewhere (a CI log, a file) it prints a plain line at each change of phase and every
few seconds in between (every 5 s, then every tenth of the time elapsed, so that an
hour-long sweep writes a line every six minutes). A timer
thread keeps both going between the sweep's reports; ``close`` stops it.
"""

from __future__ import annotations

import shutil
import sys
import threading
import time

TERMINAL_REDRAW_S = 0.1  # at most this often on a terminal
TERMINAL_TICK_S = 0.5  # the clock's redraw between reports
PLAIN_LINE_S = 5.0  # off a terminal: at least this long between lines
PLAIN_LINE_SHARE = 0.1  # ... and at least this share of the time elapsed
BAR = 20  # characters of the bar


def clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}"


class Progress:
    """Call with a SweepProgress (pistonnes.sweep.progress); ``figures(done, total)``
    with the maps drawn so far; ``stopping()`` once a stop was asked for; ``close()`` at
    the end. ``enabled=False`` shows nothing (--quiet); ``tty`` (default: whether the
    stream is a terminal) chooses the redrawn line or plain lines."""

    def __init__(
        self, stream=None, enabled: bool = True, tty: bool | None = None, now=time.monotonic, timer: bool = True
    ):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = self.stream.isatty() if tty is None else tty
        self._now = now
        self._lock = threading.Lock()
        self._state = None  # the last SweepProgress, and when it came
        self._at = 0.0
        self._figures: tuple[int, int] | None = None
        self._stopping = False
        self._shown_at = -1e9
        self._shown_phase = None
        self._drawn = False
        self._timer: threading.Thread | None = None
        self._use_timer = timer  # False: the caller calls tick() (tests)
        self._closed = threading.Event()

    # ------------------------------------------------------------------ feeding
    def __call__(self, p) -> None:
        with self._lock:
            changed = self._state is None or p.phase != self._state.phase
            self._state, self._at = p, self._now()
            if p.phase != "maps":
                self._figures = None
            self._show(force=changed or p.designs_done == p.designs_total and p.phase == "designs")
        self._start_timer()

    def figures(self, done: int, total: int) -> None:
        """The maps phase: ``done`` of ``total`` figures drawn."""
        with self._lock:
            self._figures = (done, total)
            self._show(force=done in (0, total) and not self.tty)

    def stopping(self) -> None:
        """A stop was asked for: the chunks in flight (while the maps are drawn: the
        figures being drawn) finish first (said at once on a terminal; off one, in the
        next line due)."""
        with self._lock:
            self._stopping = True
            self._show(force=self.tty)

    def tick(self) -> None:
        """Redraw the last state if due (the timer thread calls this between reports)."""
        with self._lock:
            self._show(force=self.tty)

    def close(self) -> None:
        """End the display (idempotent; safe from another thread: a process stopping at
        once does not wait long for a line being written)."""
        self._closed.set()
        locked = self._lock.acquire(timeout=1.0)
        try:
            if self.enabled and self.tty and self._drawn:
                self.stream.write("\n")
                self.stream.flush()
            self._drawn = False
            self.enabled = False
        finally:
            if locked:
                self._lock.release()

    # ------------------------------------------------------------------ showing
    def line(self, p, now: float | None = None) -> str:
        """One SweepProgress as the display shows it, ``now`` seconds on the display's
        clock (its elapsed time and time left move on from when the report came). On a
        terminal the line fits its width (fitted)."""
        since = 0.0 if now is None else max(0.0, now - self._at)
        done, total = p.designs_done, p.designs_total
        share = done / total if total else 1.0
        designs, percent = f"{done:,}/{total:,} designs", f"{100 * share:.0f} %"
        count = ""
        if p.phase == "baselines":
            count = f"baselines {p.baselines_done:,}/{p.baselines_total:,}"
        if p.phase == "maps":
            count = f"maps {self._figures[0]}/{self._figures[1]}" if self._figures else "maps"
        rate = f"{p.rate_designs_s:,.0f} designs/s" if p.rate_designs_s else ""
        elapsed = clock(p.elapsed_s + since)
        what = "the figures being drawn" if p.phase == "maps" else "the chunks in flight"
        eta = _eta(p, since, self.tty) if not self._stopping and p.phase != "maps" else ""
        if not self.tty:
            stopping = f"stopping: {what} finish first (a second signal stops at once)" if self._stopping else ""
            parts = [f"{designs} ({percent})", count, rate, f"{elapsed} elapsed", stopping or eta]
            return f"pistonnes sweep: {p.phase}: " + ", ".join(part for part in parts if part)
        filled = int(round(BAR * share))
        forms = {
            "phase": [f"{p.phase:9s}", p.phase, ""],
            "bar": [f"[{'#' * filled}{'-' * (BAR - filled)}]", ""],
            "percent": [percent],
            "designs": [designs, ""],
            "count": [count, ""],
            "rate": [rate, ""],
            "elapsed": [elapsed, ""],
            "eta": [eta, ""],
            "stopping": [f"stopping after {what} (again: at once)", "stopping (again: at once)", "stopping"]
            if self._stopping
            else [""],
        }
        return fitted(forms, max(20, shutil.get_terminal_size().columns - 1))

    def _show(self, force: bool = False) -> None:
        """Draw the last state if it is due (called with the lock held)."""
        if not self.enabled or self._state is None:
            return
        now = self._now()
        since = now - self._shown_at
        if self.tty:
            due = force or since >= TERMINAL_REDRAW_S
        else:
            elapsed = self._state.elapsed_s + now - self._at
            due = force or since >= max(PLAIN_LINE_S, PLAIN_LINE_SHARE * elapsed)
        if not due:
            return
        text = self.line(self._state, now)
        if self.tty:
            self.stream.write("\r" + text + "\033[K")
        else:
            self.stream.write(text + "\n")
        self.stream.flush()
        self._shown_at, self._drawn = now, True

    def _start_timer(self) -> None:
        if self._timer is None and self.enabled and self._use_timer:
            self._timer = threading.Thread(target=self._ticking, name="pistonnes-progress", daemon=True)
            self._timer.start()

    def _ticking(self) -> None:
        step = TERMINAL_TICK_S if self.tty else 1.0
        while not self._closed.wait(step):
            self.tick()


# what gives way first where the terminal line is wider than the terminal: each step
# takes one part to its next, shorter form ("" drops it); the percent never goes
FIT_STEPS = ("rate", "stopping", "bar", "elapsed", "count", "designs", "eta", "stopping", "phase", "phase")


def fitted(forms: dict[str, list[str]], width: int) -> str:
    """The terminal line of at most ``width`` characters: its parts in ``forms``' order,
    each part's first form (its forms run from the longest), the phase and the bar
    followed by one space and the others by two; shortened by FIT_STEPS until it fits,
    and cut at ``width`` if even the shortest does not."""
    forms = {name: list(texts) for name, texts in forms.items()}
    steps = iter(FIT_STEPS)
    while True:
        text, gap = "", ""
        for name, texts in forms.items():
            if texts[0]:
                text += gap + texts[0]
                gap = " " if name in ("phase", "bar") else "  "
        step = next(steps, None) if len(text) > width else None
        if step is None:
            return text[:width]
        if len(forms[step]) > 1:
            forms[step].pop(0)


def _eta(p, since: float, short: bool) -> str:
    """The time left, counting down from the report; ``~``: an estimate from the nominal
    rate; ``--:--``: unknown (no estimate, or a nominal one that rounds to nothing or has
    run out before this run measured its rate: 0:00:00 would jump up at the first chunk)."""
    left = None if p.eta_s is None else max(0.0, p.eta_s - since)
    if left is not None and p.eta_measured:
        return f"ETA {clock(left)}"
    if left is None or round(left) == 0:
        return "ETA --:--" + ("" if short else " (not yet known)")
    return f"ETA ~{clock(left)}" + ("" if short else " (estimate)")
