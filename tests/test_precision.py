"""MODEL.md §7 item 8 for float32: the single-precision kernel agrees with float64
statistically over the evaluation cycles (trajectories part within a cycle, as any
rounding change makes them do in this non-periodic response)."""

import dataclasses

import numpy as np
import pytest

from pistonnes.config import Config
from pistonnes.model.layout import ONE_PENDULUM
from pistonnes.solver.runner import Batch

from .helpers import engine_drive, params_array, params_dict, replicate_z, replicated

NAMES = ("severity_top", "severity_bottom", "energy", "impacts_bottom")


@pytest.mark.statistical
def test_float32_agrees_with_float64_over_the_evaluation_cycles(start_seed):
    """Eight random designs (k_t 20-110, c_t 0.005-0.03, drawn from the statistical tests'
    seed), each from the default replicates' eight starts (drawn from it too), 3 warm-up
    and 20 evaluation cycles: the float32 means over the starts of severity, energy and
    impacts lie within the combined standard error of the float64 ones, z = (mean_32 -
    mean_64) / sqrt(se_32^2 + se_64^2) with rms below 1.5 over the 32 comparisons and no
    |z| above 6.4; and no design has more than one start that fails in either precision.

    Each z is a Welch t of two sets of eight starts with the same spread, 14 degrees of
    freedom (the shared starts can only narrow it). Over 40 other seeds (320 designs)
    the z's had rms 0.84 (0.66-0.95 by metric); the rms of 8 designs resampled from
    them exceeded 1.5 in 1.2e-4 of draws. |t_14| > 6.4 has probability 1.7e-5, 5.3e-4
    for the 32. A start fails with a step at max_iter about once in 5000 trajectories:
    two in one design of these 128, about 1e-6."""
    rng = np.random.default_rng([32, start_seed])
    designs = [params_dict(k_t=rng.uniform(20, 110), c_t=rng.uniform(0.005, 0.03)) for _ in range(8)]
    cycles = 20
    batch = Batch(params_array(*designs), np.zeros(len(designs), np.int64), (engine_drive(n_cycles=3 + cycles),))
    s = dataclasses.replace(Config().solver, warmup_cycles=3, max_warmup_cycles=3, eval_cycles=cycles)
    a, b = (
        replicated(batch, dataclasses.replace(s, precision=p), ONE_PENDULUM, s.replicates, start_seed)
        for p in ("float64", "float32")
    )
    assert (a["starts_ok"] >= s.replicates - 1).all() and (b["starts_ok"] >= s.replicates - 1).all()
    z = replicate_z(a, b, NAMES)
    assert np.sqrt(np.mean(z**2)) < 1.5 and np.abs(z).max() < 6.4, np.round(z, 2)
