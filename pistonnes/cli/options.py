"""What every ``pistonnes`` command checks before it works: the results folder it may
write, and the kernel tuning that ``PISTONNES_TUNING`` names (speed only, recorded in
every file written)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from pistonnes.errors import OutputError, TuningError

TUNING_VARIABLE = "PISTONNES_TUNING"


def check_output_dir(path: Path) -> Path:
    """Refuse a results path that is a file or cannot be written, before any work: try
    to make (and remove) a folder where the results would go, which root's permission
    bits alone would not tell."""
    if path.exists() and not path.is_dir():
        raise OutputError(f"--out {str(path)!r} is a file: expected a folder (existing or new)")
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"--out {str(path)!r}: {str(probe)!r} is a file: expected a folder (existing or new)")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".pistonnes-probe-", dir=probe))
    except OSError as exc:
        raise OutputError(
            f"--out {str(path)!r}: {str(probe)!r} is not writable ({exc.strerror}); expected a folder this user can write"
        ) from None
    return path


def tuning_from_environment():
    """The kernel tuning that PISTONNES_TUNING names (None where it is not set)."""
    spec = os.environ.get(TUNING_VARIABLE)
    if spec is None:
        return None
    from pistonnes.solver.kernel_tuning import resolve_tuning

    try:
        return resolve_tuning(spec)
    except TuningError as exc:
        raise TuningError(f"{TUNING_VARIABLE} = {spec!r}: {exc}") from None
