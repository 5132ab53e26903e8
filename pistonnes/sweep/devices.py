"""Which Warp device runs a batch: ``auto`` takes the first CUDA device, else the CPU."""

from ..errors import DeviceError
from ..kernels import wp


def cuda_count() -> int:
    return wp.get_cuda_device_count()


def resolve_device(name: str) -> str:
    """'auto' | 'cpu' | 'cuda' | 'cuda:N' -> a Warp device alias that exists here."""
    n = cuda_count()
    if name == "auto":
        return "cuda:0" if n > 0 else "cpu"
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
    raise DeviceError(f"device = {name!r}: expected 'auto', 'cpu', 'cuda' or 'cuda:N'")


def device_description(alias: str) -> str:
    """Human-readable name of a device alias, e.g. 'cuda:0 (NVIDIA H100 80GB HBM3)'."""
    dev = wp.get_device(alias)
    return f"{alias} ({dev.name})" if dev.is_cuda else "cpu"


def resolve_devices(name: str) -> list[str]:
    """The devices a sweep uses: 'auto' and 'cuda' take every CUDA device (else the CPU
    for 'auto'); 'cuda:N' one device; 'cpu' the CPU."""
    if name in ("auto", "cuda"):
        n = cuda_count()
        if n > 0:
            return [f"cuda:{i}" for i in range(n)]
    return [resolve_device(name)]
