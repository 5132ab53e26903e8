"""Warp kernels: the physics on the device (equations of motion, contact, the absorber,
the corrector, per-cycle metrics and series, the active list) and how they are built
(``tuning``, ``cpu_target``). Nothing here reads or writes files or knows the host's
policy. May import: pistonnes.errors, model (docs/architecture.md)."""

import warp as wp

wp.config.log_level = wp.LOG_WARNING

from pistonnes.kernels.integrator import carry_struct, integrator_kernel  # noqa: E402
from pistonnes.kernels.tuning import Tuning  # noqa: E402

__all__ = ["Tuning", "carry_struct", "integrator_kernel", "wp"]
