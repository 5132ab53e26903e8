"""MODEL.md §7 item 8 for float32: the single-precision kernel agrees with float64
statistically over the evaluation cycles (trajectories part within a cycle, as any
rounding change makes them do in this non-periodic response)."""

import dataclasses

import numpy as np

from pistonnes.config import Config
from pistonnes.statistics import metric_columns
from pistonnes.sweep.runner import Batch, integrate

from .helpers import cycle_mean_z_scores, engine_drive, params_array, params_dict


def test_float32_agrees_with_float64_over_the_evaluation_cycles():
    """Twelve designs, 20 evaluation cycles: the float32 cycle means of severity, energy
    and impacts lie within the combined standard error of the float64 ones (4 sigma
    for the worst of 48 comparisons, 1.5 on average), and no float32 design fails."""
    rng = np.random.default_rng(32)
    designs = [params_dict(k_t=rng.uniform(20, 110), c_t=rng.uniform(0.005, 0.03)) for _ in range(12)]
    cycles = 20
    drive = engine_drive(n_cycles=3 + cycles)
    batch = Batch(params_array(*designs), np.zeros(len(designs), int), (drive,))
    rows = {}
    for precision in ("float64", "float32"):
        s = dataclasses.replace(Config().solver, precision=precision, eval_cycles=cycles)
        res = integrate(batch, s, True, "cpu")
        rows[precision] = metric_columns(res.stats, res.flags, True)
    a, b = rows["float64"], rows["float32"]
    assert (b["status"] == "ok").all() and (a["status"] == "ok").all()
    z = cycle_mean_z_scores(a, b, ("severity_top", "severity_bottom", "energy", "impacts_bottom"), cycles)
    assert z.max() < 4.0 and z.mean() < 1.5, z
