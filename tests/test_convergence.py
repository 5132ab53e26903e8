"""MODEL.md §7 item 7: at the default step and tolerance, the cycle-mean impact criteria
agree with those at half the step and a 100x tighter tolerance within their standard
errors (docs/convergence.md holds the full study)."""

import dataclasses

import numpy as np
import pytest

from pistonnes.config import Config
from pistonnes.drive.tables import OperatingPoint, build_drive
from pistonnes.statistics import metric_columns
from pistonnes.sweep.runner import Batch, design_row, integrate


def cycle_means(dt, tol, absorber, cycles=40):
    cfg = Config()
    s = dataclasses.replace(cfg.solver, dt=dt, tol=tol, eval_cycles=cycles)
    drive = build_drive(OperatingPoint.from_config(cfg), dt, s.warmup_cycles + cycles)
    res = integrate(Batch(design_row(cfg)[None, :], np.zeros(1, int), (drive,)), s, absorber, "cpu")
    return metric_columns(res.stats, res.flags, absorber).iloc[0]


@pytest.mark.parametrize("absorber", [False, True], ids=["2dof", "3dof"])
def test_defaults_agree_with_refined_step_and_tolerance(absorber):
    s = Config().solver
    default = cycle_means(s.dt, s.tol, absorber)
    refined = cycle_means(s.dt / 2, s.tol / 100, absorber)
    for name in ("severity_top", "severity_bottom", "energy"):
        se = np.hypot(default[name + "_std"], refined[name + "_std"]) / np.sqrt(40)
        assert abs(default[name] - refined[name]) < 2 * se, (name, default[name], refined[name], se)
