"""The errors that are the user's to fix, each a typed exception with a one-line message.

Library code raises these with messages worded for a Python caller (``resume=True``,
"another folder"); the command line (``pistonnes.cli.main``) words the ones that name its
flags (``--resume``, ``--out``) from their attributes. Every message names the key or
path, the value and what was expected.
"""

from __future__ import annotations

import numbers


def shown(value) -> str:
    """A value as a TOML file would hold it, for a message: numbers plainly (numpy
    scalars too, never ``np.float64(...)``), ``true``/``false``, strings quoted, lists
    in brackets and tables as ``{key = value, ...}``; ``nothing`` for no value."""
    if value is None:
        return "nothing"
    if isinstance(value, bool) or type(value).__name__ in ("bool", "bool_"):  # numpy's too
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))  # the shortest text that reads back the same number
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {shown(v)}" for k, v in value.items()) + "}"
    if hasattr(value, "tolist") and not isinstance(value, (list, tuple)):  # a numpy array
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(shown(v) for v in value) + "]"
    return str(value)


class PistonnesError(Exception):
    """Base of every error that is the user's to fix (bad config, missing file, ...).

    Picklable with its attributes (a worker process or a service may send one on)."""

    _init_args: tuple | None = None

    def __reduce__(self):
        if self._init_args is None:
            return super().__reduce__()
        return (type(self), self._init_args)


class ConfigError(PistonnesError):
    """A configuration key, value or file that cannot be used.

    The message names the key, the value and what was expected; ``key`` is the dotted
    name (``piston.m_pis``) when the problem is one key, so that a loader can add the
    file and line where that key was written.
    """

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key
        self._init_args = (message, key)


class TuningError(PistonnesError):
    """A kernel tuning spec (``PISTONNES_TUNING``, ``Tuning.from_spec``) that cannot be read."""


class DeviceError(PistonnesError):
    """A compute device that was asked for and is not there."""


class ExecutorError(PistonnesError):
    """An executor that is not registered, or options it does not take."""


class WorkersLost(ExecutorError):
    """Every worker of an executor was lost mid-sweep (a cluster's actors dead, their
    restarts used up), or a chunk lost its worker too often; the chunks completed are
    kept and the sweep resumes (``reason`` says which)."""

    def __init__(self, executor: str, reason: str):
        super().__init__(
            f"executor {executor!r}: {reason}; the chunks completed are kept: expected live workers, then resume=True to complete the sweep"
        )
        self.executor, self.reason = executor, reason
        self._init_args = (executor, reason)


class OutputError(PistonnesError):
    """A results folder that cannot be written, or holds another run's results.

    ``folder`` is the folder's path as given (a string), when the error is about one."""

    def __init__(self, message: str, folder: str | None = None):
        super().__init__(message)
        self.folder = folder
        self._init_args = (message, folder)


class FolderBusy(OutputError):
    """Another running sweep holds the folder's lock (``holder``: 'pid N')."""

    def __init__(self, folder: str, holder: str):
        super().__init__(
            f"{folder!r} is in use by a running pistonnes sweep ({holder}); expected a folder no other sweep is writing",
            folder,
        )
        self.holder = holder
        self._init_args = (folder, holder)


class ForeignResults(OutputError):
    """The folder holds sweep results without a pistonnes manifest: not ours to overwrite."""

    def __init__(self, folder: str):
        super().__init__(
            f"{folder!r} holds results without a pistonnes manifest; expected an empty folder or a pistonnes sweep's",
            folder,
        )
        self._init_args = (folder,)


class ConfigMismatch(OutputError):
    """The folder holds results computed with other settings.

    ``differences``: (setting, value there, value here) for each differing setting, the
    setting written ``[section] key`` and the values as TOML would show them; empty when
    the folder's manifest predates stored configs and only ``hashes`` (there, here) differ.
    """

    def __init__(self, folder: str, differences: list[tuple[str, str, str]], hashes: tuple[str, str]):
        self.differences = list(differences)
        self.hashes = tuple(hashes)
        super().__init__(f"{folder!r} {self.what()}: expected {self.same()}, or another folder", folder)
        self._init_args = (folder, self.differences, self.hashes)

    def same(self) -> str:
        return "the same setting" if len(self.differences) == 1 else "the same settings"

    def what(self) -> str:
        """'holds results computed with X = a; this config has b' (the words shared by
        the library's and the command line's message)."""
        if not self.differences:
            return f"holds the results of config {self.hashes[0]}; this config is {self.hashes[1]}"
        shown = self.differences[:3]
        more = len(self.differences) - len(shown)
        if len(shown) == 1:
            setting, there, here = shown[0]
            text = f"holds results computed with {setting} = {there}; this config has {here}"
        else:
            there = ", ".join(f"{s} = {a}" for s, a, _ in shown)
            here = ", ".join(f"{s} = {b}" for s, _, b in shown)
            text = f"holds results computed with {there}; this config has {here}"
        return text + (f" (and {more} more setting{'s' if more > 1 else ''})" if more else "")


class DeviceKindMismatch(OutputError):
    """A resume on another kind of device than the one the sweep started on (results
    differ by device: CPU and GPU round differently)."""

    def __init__(self, folder: str, started_on: str, asked: str):
        super().__init__(
            f"{folder!r} was started on {started_on}; this run is on {asked}: expected device {started_on!r} to resume it (results differ by device)",
            folder,
        )
        self.started_on, self.asked = started_on, asked
        self._init_args = (folder, started_on, asked)


class ChunkSizeMismatch(OutputError):
    """A resume that asks for another chunk size than the sweep was started with: a
    resumed sweep keeps its chunking (its files and manifest are per chunk)."""

    def __init__(self, folder: str, started: int, asked: int):
        super().__init__(
            f"chunk_size = {asked}: {folder!r} was started with chunks of {started} design{'s' if started != 1 else ''}, and a resumed sweep keeps its chunking; expected chunk_size={started} or None",
            folder,
        )
        self.started, self.asked = started, asked
        self._init_args = (folder, started, asked)


class UnfinishedSweep(OutputError):
    """The folder holds an unfinished sweep of this config and resume was not asked for."""

    def __init__(self, folder: str, chunks_done: int, chunks_total: int):
        super().__init__(
            f"{folder!r} holds an unfinished sweep of this config ({chunks_done} of {chunks_total} chunks); expected resume=True to continue it",
            folder,
        )
        self.chunks_done, self.chunks_total = chunks_done, chunks_total
        self._init_args = (folder, chunks_done, chunks_total)


class WriteFailed(OutputError):
    """Writing into the folder failed mid-sweep (``reason``, e.g. 'No space left on
    device'); the ``chunks_done`` completed chunks are kept and the sweep resumes."""

    def __init__(self, folder: str, reason: str, chunks_done: int):
        super().__init__(
            f"writing into {folder!r} failed: {reason}; the {chunks_done} completed chunk(s) are kept: expected room to write; free some and resume",
            folder,
        )
        self.reason, self.chunks_done = reason, chunks_done
        self._init_args = (folder, reason, chunks_done)


class NotASweep(OutputError):
    """A folder that holds no pistonnes sweep (read_sweep, pistonnes plot)."""

    def __init__(self, folder: str, reason: str):
        super().__init__(f"{folder!r} {reason}; expected a folder written by a pistonnes sweep", folder)
        self.reason = reason
        self._init_args = (folder, reason)


class SweepUnfinished(OutputError):
    """A question for a finished sweep (its maps, its best designs) asked of an unfinished
    one: its designs are in designs.unfinished/ until a resume completes it."""

    def __init__(self, folder: str, chunks_done: int, chunks_total: int):
        super().__init__(
            f"{folder!r} holds an unfinished sweep ({chunks_done} of {chunks_total} chunks): expected a finished one; resume the sweep to finish it",
            folder,
        )
        self.chunks_done, self.chunks_total = chunks_done, chunks_total
        self._init_args = (folder, chunks_done, chunks_total)


class SweepCancelled(PistonnesError):
    """run_sweep stopped between chunks because its ``cancel`` event was set.

    The folder ``out`` is left resumable: its manifest lists the ``chunks_done`` of
    ``chunks_total`` design chunks whose files are complete, and ``run_sweep(...,
    resume=True)`` completes it to the dataset an uninterrupted run gives. Where the
    chunks that finished were the last, the dataset is complete (only its maps are not
    drawn)."""

    def __init__(self, out: str, chunks_done: int, chunks_total: int):
        if chunks_done == chunks_total:
            kept = f"with all {chunks_total} chunks kept: the dataset is complete, its maps not drawn"
        else:
            kept = f"after {chunks_done} of {chunks_total} chunks; resume=True continues it"
        super().__init__(f"sweep into {out!r} cancelled {kept}")
        self.out, self.chunks_done, self.chunks_total = out, chunks_done, chunks_total
        self._init_args = (out, chunks_done, chunks_total)


class QueryError(PistonnesError):
    """A question about finished results that they cannot answer: a map or slice outside
    the swept axes or values, a metric the dataset does not hold."""


class ServiceError(PistonnesError):
    """A sweep service refused or could not answer a request (pistonnes.service): the
    server's one-line ``detail``, with the HTTP ``status`` (0 where none came back: the
    server could not be reached)."""

    def __init__(self, message: str, status: int = 0):
        super().__init__(message)
        self.status = status
        self._init_args = (message, status)
