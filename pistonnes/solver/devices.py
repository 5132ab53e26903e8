"""Which Warp device runs a batch: ``auto`` takes the first CUDA device, else the CPU.

Warp's C library prints "Warp CUDA warning: Could not find or load the NVIDIA CUDA
driver..." on stderr when it initialises on a machine without one. Where no CUDA device
was asked for ('cpu', or 'auto', which then takes the CPU) that line is noise, so
:func:`init_warp` holds it back; every other line Warp prints then is passed on, and
where CUDA was asked for ('cuda', 'cuda:N') nothing is held back.
"""

import os
import re
import sys
import tempfile
import threading

from pistonnes.errors import DeviceError
from pistonnes.kernels import wp

DRIVER_WARNING = "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"


def init_warp(requested: str, init=None) -> None:
    """Initialise Warp for a run that asked for device ``requested``, once per process
    (later calls return at once, so that no two threads redirect stderr); ``init``: the
    initialiser to run instead of ``wp.init`` (always run)."""
    global _initialised
    with _init_lock:
        if init is None and _initialised:
            return
        _init(requested, init or wp.init)
        _initialised = init is None or _initialised


_initialised = False
_init_lock = threading.Lock()


def _init(requested: str, init) -> None:
    if requested.startswith("cuda"):
        init()
        return
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as captured:  # Warp's C library writes to fd 2 itself
            os.dup2(captured.fileno(), 2)
            try:
                init()
            finally:
                os.dup2(saved, 2)
            captured.seek(0)
            text = captured.read().decode(errors="replace")
    finally:
        os.close(saved)
    kept = "".join(line for line in text.splitlines(keepends=True) if not line.startswith(DRIVER_WARNING))
    if kept:
        sys.stderr.write(kept)
        sys.stderr.flush()


def cuda_count() -> int:
    return wp.get_cuda_device_count()


def check_device_name(name) -> None:
    """Refuse, in one line and before Warp is touched, a device name that is none of
    'auto', 'cpu', 'cuda' and 'cuda:N' (N = 0, 1, ...)."""
    if not (isinstance(name, str) and (name in ("auto", "cpu", "cuda") or re.fullmatch(r"cuda:[0-9]+", name))):
        raise DeviceError(f"device = {name!r}: expected 'auto', 'cpu', 'cuda' or 'cuda:N'")


def resolve_device(name: str) -> str:
    """'auto' | 'cpu' | 'cuda' | 'cuda:N' -> a Warp device alias that exists here."""
    check_device_name(name)
    init_warp(name)
    n = cuda_count()
    if name == "cpu":
        return "cpu"
    if name == "cuda" or name.startswith("cuda:"):
        index = 0 if name == "cuda" else int(name.split(":", 1)[1])
        if n == 0:
            raise DeviceError(
                f"device = {name!r}: no CUDA device is available on this machine; expected 'cpu' or 'auto'"
            )
        if index >= n:
            raise DeviceError(f"device = {name!r}: this machine has {n} CUDA device(s), cuda:0 to cuda:{n - 1}")
        return f"cuda:{index}"
    return "cuda:0" if n > 0 else "cpu"  # 'auto'


def device_description(alias: str) -> str:
    """Human-readable name of a device alias, e.g. 'cuda:0 (NVIDIA H100 80GB HBM3)'."""
    dev = wp.get_device(alias)
    return f"{alias} ({dev.name})" if dev.is_cuda else "cpu"


def resolve_devices(name: str) -> list[str]:
    """The devices a sweep uses: 'auto' and 'cuda' take every CUDA device (else the CPU
    for 'auto'); 'cuda:N' one device; 'cpu' the CPU."""
    check_device_name(name)
    init_warp(name)
    if name in ("auto", "cuda"):
        n = cuda_count()
        if n > 0:
            return [f"cuda:{i}" for i in range(n)]
    return [resolve_device(name)]


def remote_devices(name: str, executor: str) -> list[str]:
    """The device kind of a sweep whose workers run elsewhere (``executor``'s, e.g. Ray
    actors on a cluster's nodes), as asked: ['cuda'] (one worker per GPU of the cluster,
    each given its own) or ['cpu'], without looking for, or initialising, a GPU on this
    machine; 'auto' takes this machine's kind."""
    check_device_name(name)
    if name in ("cpu", "cuda"):
        return [name]
    if name.startswith("cuda:"):
        raise DeviceError(
            f"device = {name!r}: with executor {executor!r} each worker is given a GPU of its own by the cluster; expected 'cuda', 'cpu' or 'auto'"
        )
    return ["cuda" if resolve_devices("auto")[0].startswith("cuda") else "cpu"]  # 'auto'
