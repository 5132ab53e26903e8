"""How a run's files say how they were made: the metadata that every Parquet table of a
single run, a sweep and an optimisation carries (pistonnes.io.parquet writes each entry
as ``pistonnes.<key>``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pistonnes import __version__

if TYPE_CHECKING:
    from pistonnes.config import Config


def run_provenance(cfg: Config, config_hash: str, device: str, tuning: dict, **extra) -> dict:
    """The metadata of a run's files: the config ``cfg`` and ``config_hash`` (the hash its
    kind of run keys results by), the versions of pistonnes and Warp, ``device`` (in
    words), the precision, then what the kind of run adds (``extra``, in its order: a
    sweep's axes, an optimisation's spec) and last ``tuning``
    (pistonnes.solver.kernel_tuning.tuning_metadata)."""
    import warp

    return {
        "config": cfg.to_dict(),
        "config_hash": config_hash,
        "pistonnes_version": __version__,
        "warp_version": warp.config.version,
        "device": device,
        "precision": cfg.solver.precision,
        **extra,
        "tuning": tuning,
    }
