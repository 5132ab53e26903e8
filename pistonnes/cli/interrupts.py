"""SIGINT and SIGTERM for a command line that can stop between chunks of work.

The first SIGINT (Ctrl-C) or SIGTERM sets an event (``run_sweep``'s ``cancel``) at once,
from a thread that reads the signal's wake-up byte, so it is seen even while the main
thread is inside a long C call; the work then stops between chunks, and the command
prints one line and exits 128 + the signal's number (130, 143). Where there are no
chunks to stop between (``interruptible``: before the sweep's chunks begin) the signal
raises KeyboardInterrupt in the main thread instead, as Ctrl-C does by default. A second signal ends the process at once: ``at_once(signum)``
(which prints its line) and ``os._exit(128 + signum)``; the worker processes end with it
(pistonnes.solver.host.follow_parent), and a sweep folder is left as a SIGKILL leaves it:
resumable, its manifest listing exactly the complete chunks.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def exit_status(signum: int) -> int:
    """The status a shell gives a command ended by ``signum``: 130 (SIGINT), 143 (SIGTERM)."""
    return 128 + int(signum)


class StopOnSignal:
    """A context manager for the main thread (elsewhere it does nothing): see the module.

    ``cancel``: the event set by the first signal; ``interruptible()``: whether the main
    thread should be interrupted (KeyboardInterrupt) rather than left to stop between
    chunks; ``on_first(signum)``: called from the watcher thread on the first signal
    (e.g. to show "stopping" on a terminal); ``at_once(signum)``: called from the watcher
    thread on the second, just before the process exits. ``signum``: the first signal,
    None while none came."""

    def __init__(
        self,
        cancel: threading.Event,
        interruptible: Callable[[], bool],
        on_first: Callable[[int], None] = lambda signum: None,
        at_once: Callable[[int], None] = lambda signum: None,
    ):
        self.cancel, self.interruptible = cancel, interruptible
        self.on_first, self.at_once = on_first, at_once
        self.signum: int | None = None
        self._active = False

    def __enter__(self) -> StopOnSignal:
        if threading.current_thread() is not threading.main_thread():
            return self
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)
        self._old_fd = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        self._old = {s: signal.signal(s, self._handler) for s in SIGNALS}
        self._active = True
        threading.Thread(target=self._watch, name="pistonnes-signals", daemon=True).start()
        return self

    def __exit__(self, *exc) -> None:
        if not self._active:
            return
        for s, handler in self._old.items():
            signal.signal(s, handler)
        signal.set_wakeup_fd(self._old_fd)
        os.close(self._write)  # the watcher reads end-of-file and ends
        self._active = False

    def _handler(self, signum, frame) -> None:
        """The Python-level handler (main thread, between bytecodes): the watcher has
        seen the signal already; interrupt the main thread where the work cannot stop
        between chunks."""
        if self.signum is None:
            self.signum = signum
        if self.interruptible():
            raise KeyboardInterrupt

    def _watch(self) -> None:
        seen = 0
        try:
            while True:
                data = os.read(self._read, 64)
                if not data:
                    return
                for signum in data:
                    if signum not in SIGNALS:
                        continue
                    seen += 1
                    if seen == 1:
                        if self.signum is None:
                            self.signum = signum
                        self.cancel.set()
                        self.on_first(signum)
                    else:
                        try:
                            self.at_once(signum)
                        finally:
                            os._exit(exit_status(signum))
        finally:
            os.close(self._read)
