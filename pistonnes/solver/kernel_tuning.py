"""The kernel tuning a run uses (pistonnes.kernels.Tuning: speed only) and how a dataset
records it."""

from __future__ import annotations

import dataclasses

from pistonnes.errors import TuningError


def resolve_tuning(tuning):
    """A Tuning from None (the default), a Tuning, or a spec string (Tuning.from_spec,
    'accept=select,slices=4'); a bad spec is a TuningError naming the item."""
    from pistonnes.kernels.tuning import Tuning

    if tuning is None:
        return Tuning()
    if isinstance(tuning, str):
        _refuse_solver_keys(tuning)
        try:
            return Tuning.from_spec(tuning)
        except ValueError as exc:
            raise TuningError(str(exc)) from None
    if not isinstance(tuning, Tuning):
        raise TuningError(f"tuning = {type(tuning).__name__}: expected a pistonnes.kernels.Tuning or its spec string")
    return tuning


def tuning_metadata(tuning, device_is_cuda: bool) -> dict:
    """``pistonnes.tuning`` of a dataset: the tuning asked for (its spec and fields) and
    the fields it resolves to on the run's kind of device (Tuning.for_device); for a CPU
    run also ``cpu_target``, the instruction set its kernels were compiled for
    (kernels/cpu_target.py: its name, x86-64-v3 or a fallback, and why a fallback), which
    decides its bits."""
    meta = {
        "spec": tuning.spec(),
        "requested": tuning.to_dict(),
        "device_kind": "cuda" if device_is_cuda else "cpu",
        "resolved": tuning.for_device(device_is_cuda).to_dict(),
    }
    if not device_is_cuda:
        from pistonnes.kernels.cpu_target import cpu_target

        meta["cpu_target"] = cpu_target().metadata()
    return meta


def _refuse_solver_keys(spec: str) -> None:
    """A [solver] key in a tuning spec (predictor=2, tol=...) changes results, so it is
    the config's to set, hashed and recorded with it: say so rather than 'unknown key'."""
    from pistonnes.config import Solver

    solver_keys = {f.name for f in dataclasses.fields(Solver)}
    for item in filter(None, (x.strip() for x in spec.split(","))):
        key = item.partition("=")[0].strip()
        if key in solver_keys:
            raise TuningError(
                f"kernel tuning {item!r}: {key} is a [solver] setting, which changes results; expected it in the config's [solver] section"
            )
