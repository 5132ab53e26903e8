"""One launch of the integrator on CUDA, for a profiler to look at.

    ncu --section SpeedOfLight --section Occupancy -k regex:integrate python benchmarks/one_launch.py [N] [STEPS] [TUNING]

TUNING is a kernel tuning spec (Tuning.from_spec, e.g. "accept=branch,min_blocks=6"),
the default when left out.
"""

import dataclasses
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.integrator import horizon_drive, random_designs  # noqa: E402
from pistonnes.config import Config  # noqa: E402
from pistonnes.kernels import Tuning  # noqa: E402
from pistonnes.model.layout import ONE_PENDULUM
from pistonnes.solver.runner import Batch, integrate  # noqa: E402

n = int(sys.argv[1]) if len(sys.argv) > 1 else 262144
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 2000
tuning = Tuning.from_spec(sys.argv[3] if len(sys.argv) > 3 else "")
solver = dataclasses.replace(Config().solver, warmup_cycles=0, eval_cycles=1)
res = integrate(
    Batch(random_designs(n), np.zeros(n, dtype=np.int64), (horizon_drive(steps),)),
    solver,
    ONE_PENDULUM,
    "cuda:0",
    tuning=tuning,
)
print(f"one launch: {n} designs x {steps} steps in {res.run_s:.3f} s")
