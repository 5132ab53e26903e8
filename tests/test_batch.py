"""MODEL.md §7 items 9 and 8: a design's result does not depend on its neighbours, its
place in the batch or the batch size; CPU and CUDA agree."""

import dataclasses

import numpy as np
import pytest

from pistonnes.config import Config
from pistonnes.model.layout import BASELINE, METRIC_NAMES, ONE_PENDULUM, S_CYCLES
from pistonnes.solver.runner import Batch, integrate

from .helpers import column, engine_drive, params_array, params_dict, replicate_z, replicated, solver


def random_designs(rng, n):
    return [
        params_dict(
            k_t=rng.uniform(10, 110),
            c_t=rng.uniform(0, 0.045),
            mass_ratio=rng.uniform(0.05, 0.2),
            L_t=rng.uniform(0.04, 0.06),
            clearance=rng.uniform(14e-6, 24e-6),
        )
        for _ in range(n)
    ]


def two_speed_drives(n_cycles=2):
    cfg = Config()
    slow = dataclasses.replace(cfg, speed=dataclasses.replace(cfg.speed, speed_rpm=3000.0))
    return engine_drive(cfg, n_cycles=n_cycles), engine_drive(slow, n_cycles=n_cycles)


@pytest.mark.parametrize("device", ["cpu", pytest.param("cuda:0", marks=pytest.mark.cuda)])
@pytest.mark.parametrize("model", [BASELINE, ONE_PENDULUM], ids=["2dof", "3dof"])
def test_design_result_independent_of_batch_place_and_size(device, model):
    """The same design alone, and at position 37 of 300 random designs at two speeds,
    gives bit-identical statistics: one thread per design, nothing shared but the drive."""
    rng = np.random.default_rng(9)
    drives = two_speed_drives()
    target = params_dict(k_t=42.0, c_t=0.013)
    s = solver(warmup_cycles=1, eval_cycles=1)
    alone = integrate(Batch(params_array(target), np.array([1]), drives), s, model, device)
    others = random_designs(rng, 300)
    others[37] = target
    ops = rng.integers(0, 2, size=300)
    ops[37] = 1
    crowd = integrate(Batch(params_array(*others), ops, drives), s, model, device)
    assert alone.stats[0, S_CYCLES] == 1
    np.testing.assert_array_equal(crowd.stats[37], alone.stats[0])
    assert crowd.flags[37] == alone.flags[0]
    # and the neighbours really were different designs
    assert len({tuple(r) for r in crowd.stats[:, :4]}) > 150


@pytest.mark.cuda
@pytest.mark.statistical
def test_cuda_agrees_with_cpu(start_seed):
    """float64 on CUDA and on the CPU: the same trajectory to rounding over a short
    horizon (fused multiply-adds differ, so not bitwise), and cycle statistics that
    agree within their standard errors over the evaluation cycles: 8 random designs
    (drawn from the statistical tests' seed), each from the default replicates' eight
    starts (drawn from it too) on both devices, 3 warm-up and 10 evaluation cycles: z =
    (mean_cuda - mean_cpu) / sqrt(se_cpu^2 + se_cuda^2) for severity, energy and peak
    force with rms below 2.3 over the 32 comparisons and no |z| above 6.4.

    Each z is a Welch t of two sets of eight starts with the same spread, 14 degrees of
    freedom (the shared starts can only narrow it): even if a design's four z's moved
    together, the rms of 8 designs' |t_14| exceeds 2.3 in 5e-4 of draws, and |t_14| >
    6.4 has probability 1.7e-5, 5.3e-4 for the 32. (The CPU's float32 and predictor-order
    tests, the same comparison of two roundings, saw rms 0.84-0.90 over 40 seeds.)"""
    drive = engine_drive(n_cycles=1)
    p = params_dict()
    from .helpers import run

    cpu = run(p, drive, ONE_PENDULUM, device="cpu", stride=1).history[0]
    gpu = run(p, drive, ONE_PENDULUM, device="cuda:0", stride=1).history[0]
    m = int(0.05 * drive.n_steps)
    c = p["clearance"]
    assert np.abs(column(cpu, "e_t")[:m] - column(gpu, "e_t")[:m]).max() < 1e-9 * c
    assert np.abs(column(cpu, "gamma")[:m] - column(gpu, "gamma")[:m]).max() < 1e-9

    s = solver(max_warmup_cycles=3)  # a fixed warm-up: a design of c_t near 0 may not settle within the budget
    designs = random_designs(np.random.default_rng([8, start_seed]), 8)
    batch = Batch(params_array(*designs), np.zeros(8, int), (engine_drive(n_cycles=s.max_cycles),))
    a, b = (replicated(batch, s, ONE_PENDULUM, s.replicates, start_seed, device=dev) for dev in ("cpu", "cuda:0"))
    assert (a["starts_ok"] >= s.replicates - 1).all() and (b["starts_ok"] >= s.replicates - 1).all()
    z = replicate_z(a, b, ("severity_top", "severity_bottom", "energy", "force_peak"))
    assert np.sqrt(np.mean(z**2)) < 2.3 and np.abs(z).max() < 6.4, np.round(z, 2)
    assert set(METRIC_NAMES) <= set(a.columns)
