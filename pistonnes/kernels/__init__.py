"""Warp kernels: the physics on the device. Nothing here reads or writes files."""

import warp as wp

wp.config.log_level = wp.LOG_WARNING

from pistonnes.kernels.integrator import carry_struct, integrator_kernel  # noqa: E402
from pistonnes.kernels.tuning import Tuning  # noqa: E402

__all__ = ["Tuning", "carry_struct", "integrator_kernel", "wp"]
