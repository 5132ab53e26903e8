"""MODEL.md §7 item 7: at the default step and tolerance, the cycle-mean impact criteria
agree with those at half the step and a 100x tighter tolerance within their standard
errors (docs/convergence.md holds the full study)."""

import dataclasses

import numpy as np
import pytest

from pistonnes.config import Config
from pistonnes.drive.tables import OperatingPoint, build_drive
from pistonnes.model.layout import BASELINE, ONE_PENDULUM, Model
from pistonnes.solver.runner import Batch, design_row

from .helpers import replicated

NAMES = ("severity_top", "severity_bottom", "energy")


def replicate_means(dt: float, tol: float, model: Model, seed: int):
    """The default design (3500 rpm) or its 2-DOF baseline from the default replicates'
    starts drawn from ``seed``, with the default solver at step ``dt`` and tolerance
    ``tol``: tests/helpers.replicated's row."""
    cfg = Config()
    s = dataclasses.replace(cfg.solver, dt=dt, tol=tol)
    drive = build_drive(OperatingPoint.from_config(cfg), dt, s.max_cycles)
    return replicated(Batch(design_row(cfg)[None, :], np.zeros(1, np.int64), (drive,)), s, model, s.replicates, seed)


@pytest.mark.statistical
@pytest.mark.parametrize("model", [BASELINE, ONE_PENDULUM], ids=["2dof", "3dof"])
def test_defaults_agree_with_refined_step_and_tolerance(model, start_seed):
    """The same eight starts (the default replicates, drawn from the statistical tests'
    seed) at the defaults and at half the step and a 100x tighter tolerance: each run's
    means over its starts of severity top and bottom and energy differ by less than 4.72
    combined standard errors sqrt(se_d^2 + se_r^2) plus 1 % of the value, the 5 us
    step's own bias.

    Each z = (refined - default) / sqrt(se_d^2 + se_r^2) is a Welch t of two sets of
    eight starts with the same spread: 14 degrees of freedom (the shared starts, whose
    runs part within a cycle, can only narrow it), and |t_14| > 4.72 has probability
    3.3e-4, 1e-3 for the three. The default step is not exact, though: at 16 starts
    over 15 other seeds half the step raised both severities by 0.5-0.6 % (+- 0.1-0.25 %)
    and the energy by 0.1-0.3 %, while the tighter tolerance changed nothing beyond +-
    0.2 %; against the 0.5-1.4 % standard errors of eight starts that bias alone moves z
    by about one (its mean over 40 seeds: +0.9 to +1.3 for severity_bottom), which the
    1 % allowance takes back. A bias of 4-11 % (by metric) fails the test."""
    s = Config().solver
    default = replicate_means(s.dt, s.tol, model, start_seed)
    refined = replicate_means(s.dt / 2, s.tol / 100, model, start_seed)
    assert (default["starts_ok"] >= s.replicates - 1).all() and (refined["starts_ok"] >= s.replicates - 1).all()
    for name in NAMES:
        diff = abs(refined[name].iloc[0] - default[name].iloc[0])
        se = np.hypot(default[name + "_se"].iloc[0], refined[name + "_se"].iloc[0])
        assert diff < 4.72 * se + 0.01 * abs(default[name].iloc[0]), (name, diff / se, diff / default[name].iloc[0])
