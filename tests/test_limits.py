"""MODEL.md §7 item 5: the absorber's limits. A vanishing absorber gives back the 2-DOF
piston; a very stiff one behaves as a mass rigidly attached to the piston; a vanishing
second pendulum gives back the one-pendulum model."""

import itertools

import numpy as np
import pytest

from pistonnes.config import Config
from pistonnes.drive.tables import OperatingPoint, build_drive
from pistonnes.model.layout import BASELINE, ONE_PENDULUM, S_MAXITER_STEPS, pendulums
from pistonnes.solver.runner import Batch

from .helpers import (
    column,
    engine_drive,
    function_drive,
    params_array,
    params_dict,
    pendulum_design,
    replicate_z,
    replicated,
    run,
)


def test_vanishing_absorber_reproduces_the_2dof_piston():
    """A geometrically similar absorber of mass ratio mu (stiffness and damping scaled
    with mu) perturbs the 2-DOF trajectory by O(mu): over the first tenth of a cycle
    (several impacts) the difference falls tenfold per decade of mu and is below
    1e-5 clearances at mu = 1e-6."""
    drive = engine_drive(n_cycles=1)
    m = int(0.1 * drive.n_steps)
    base = params_dict()
    c = base["clearance"]
    e_2dof = column(run(base, drive, BASELINE, stride=1, tol=1e-10).history[0], "e_t")[:m]
    onsets = np.sum(np.diff((np.abs(e_2dof) > c).astype(int)) == 1)
    assert onsets >= 4
    diffs = []
    for mu in (1e-4, 1e-5, 1e-6):
        s = mu / base["mass_ratio"]
        p = params_dict(mass_ratio=mu, k_t=base["k_t"] * s, c_t=base["c_t"] * s)
        res = run(p, drive, ONE_PENDULUM, stride=1, tol=1e-10)
        assert res.flags[0] == 0
        diffs.append(np.abs(column(res.history[0], "e_t")[:m] - e_2dof).max() / c)
    assert diffs[-1] < 1e-5
    for big, small in itertools.pairwise(diffs):
        assert 5 < big / small < 20


def rigid_equivalent(p: dict) -> dict:
    """The 2-DOF piston that carries the pendulum mass rigidly on its axis, L_t below the
    pin: mass, CG and inertia combined; contact damping kept at the same c_H."""
    m, m_pin, a, b, L_t = p["m_pis"], p["m_pin"], p["a"], p["b"], p["L_t"]
    m_t = p["mass_ratio"] * (m + m_pin)
    b2 = (m * b + m_t * (a + L_t)) / (m + m_t)
    I2 = p["I_pis"] + m * (b2 - b) ** 2 + m_t * (a + L_t - b2) ** 2
    zeta = p["zeta_H"] * np.sqrt((m + m_pin) / (m + m_t + m_pin))
    return {**p, "m_pis": m + m_t, "b": b2, "I_pis": I2, "zeta_H": zeta}


def test_stiff_absorber_moves_as_a_rigidly_attached_mass():
    """A stiff, critically damped absorber (k_l up to 1e7 N m/rad) drags the pendulum
    along with the piston: its trajectory approaches that of a 2-DOF piston carrying the
    mass rigidly, the difference falling about tenfold per decade of k_l. The drive has
    side load but no axial acceleration (y_dd + g = 0): with it, the pendulum's tilted
    axial load m_t L_t (y_dd + g) sin(gamma) adds a moment that the small-tilt 2-DOF
    model neglects for its own mass, so only there is the equivalence exact."""
    w = 366.0
    dt = 1e-6
    n = int(0.005 / dt)
    drive = function_drive(n, dt, lambda t: (0 * t, 0.25 * np.sin(w * t), 10000 * (1 + np.cos(w * t))))
    base = params_dict()
    c = base["clearance"]
    m_t = base["mass_ratio"] * (base["m_pis"] + base["m_pin"])
    rigid = run(rigid_equivalent(base), drive, BASELINE, stride=1, tol=1e-10)
    e_rigid = column(rigid.history[0], "e_t")
    assert np.sum(np.diff((np.abs(e_rigid) > c).astype(int)) == 1) >= 3
    diffs = []
    for k_l in (1e6, 1e7):
        c_t = 2 * np.sqrt(k_l * m_t * base["L_t"] ** 2)
        res = run(params_dict(k_t=0.0, k_l=k_l, c_t=c_t), drive, ONE_PENDULUM, stride=1, tol=1e-10, max_iter=100)
        assert res.flags[0] == 0 and res.stats[0, S_MAXITER_STEPS] == 0
        diffs.append(np.abs(column(res.history[0], "e_t") - e_rigid).max() / c)
    assert diffs[1] < 2e-2
    assert diffs[0] / diffs[1] > 5


def _with_vanishing_second(p: dict, mu: float) -> dict:
    """p's pendulum and a second one of mass ratio mu, geometrically similar to the first
    with its k_t, k_l and c_t scaled by mu / mu_1 (the same natural frequency and damping
    ratio: its own motion is as slow as the first's)."""
    s = mu / p["mass_ratio"]
    second = dict(mass_ratio=mu, L_t=p["L_t"], k_t=p["k_t"] * s, k_l=p["k_l"] * s, c_t=p["c_t"] * s)
    return pendulum_design(pendulums(2), p, {}, second)


def test_a_vanishing_second_pendulum_perturbs_the_one_pendulum_trajectory_by_its_mass():
    """A second pendulum of mass ratio mu_2 beside the first, similar to it (stiffness
    and damping scaled with mu_2), moves the piston and the first pendulum by O(mu_2):
    over the first tenth of a cycle (several impacts) their difference from the
    one-pendulum trajectory falls tenfold per decade of mu_2 and is below 1e-5
    clearances (and 1e-5 of the first pendulum's swing) at mu_2 = 1e-6."""
    drive = engine_drive(n_cycles=1)
    m = int(0.1 * drive.n_steps)
    p = params_dict(k_t=40.0, c_t=0.015)
    c = p["clearance"]
    one = run(p, drive, ONE_PENDULUM, stride=1, tol=1e-10).history[0]
    e_one, g_one = column(one, "e_t")[:m], column(one, "gamma")[:m]
    assert np.sum(np.diff((np.abs(e_one) > c).astype(int)) == 1) >= 4
    two = pendulums(2)
    diffs = []
    for mu in (1e-4, 1e-5, 1e-6):
        res = run(_with_vanishing_second(p, mu), drive, two, stride=1, tol=1e-10)
        assert res.flags[0] == 0
        h = res.history[0]
        diffs.append(
            max(
                np.abs(column(h, "e_t", two)[:m] - e_one).max() / c,
                np.abs(column(h, "gamma_1", two)[:m] - g_one).max() / np.abs(g_one).max(),
            )
        )
    assert diffs[-1] < 1e-5, diffs
    for big, small in itertools.pairwise(diffs):
        assert 5 < big / small < 20, diffs


SECOND_PAIRS = [(m, m) for m in ("severity_top", "severity_bottom", "impacts_top", "impacts_bottom", "energy")]
SECOND_PAIRS += [("slap_ke", "slap_ke"), ("force_peak", "force_peak")]
SECOND_PAIRS += [("gamma_peak", "gamma_peak_1"), ("rel_angle_peak", "rel_angle_peak_1")]


def _vanishing_second_z(seed: int, k: int = 8):
    """Six one-pendulum designs (k_t 20-110 N m/rad^3, c_t 0.01 and 0.03 N m s/rad, 3500
    rpm) and the same beside a second pendulum of mass ratio 1e-6, each from the k starts
    ``seed`` draws: the two replicate tables and z [6, 9] of SECOND_PAIRS."""
    cfg = Config()
    s = cfg.solver
    drive = build_drive(OperatingPoint.from_config(cfg), s.dt, s.max_cycles)
    two = pendulums(2)
    designs = [params_dict(k_t=k_t, c_t=c_t) for k_t in (20.0, 65.0, 110.0) for c_t in (0.01, 0.03)]
    rows = np.zeros(len(designs), dtype=np.int64)
    a = replicated(Batch(params_array(*designs), rows, (drive,)), s, ONE_PENDULUM, k, seed)
    second = [_with_vanishing_second(p, 1e-6) for p in designs]
    b = replicated(Batch(params_array(*second, model=two), rows, (drive,)), s, two, k, seed)
    return a, b, replicate_z(a, b, [m for m, _ in SECOND_PAIRS], [m for _, m in SECOND_PAIRS])


@pytest.mark.statistical
def test_a_vanishing_second_pendulum_leaves_the_one_pendulum_statistics_unchanged(start_seed):
    """Beside each of six one-pendulum designs (k_t 20-110 N m/rad^3, c_t 0.01 and 0.03
    N m s/rad, 3500 rpm), a second pendulum of mass ratio 1e-6, similar to the first,
    changes no cycle statistic of the piston or of the first pendulum beyond its
    standard errors: each model runs from the same eight starts drawn from the
    statistical tests' seed, the runs part within a cycle (a non-periodic response
    redrawn by any perturbation), and the replicates' means are two samples of one
    statistic, so that z = (mean_2 - mean_1) / sqrt(se_1^2 + se_2^2) over 9 metrics and 6
    designs has an rms below 1.5 and no |z| above 6.8, with at most one start of a
    design failed in either model.

    Each z is a Welch t of two sets of eight starts with the same spread, 14 degrees of
    freedom (the shared starts can only narrow it). Over 40 other seeds the z's had rms
    0.92 (0.61-1.11 by metric) and reached 4.52 (a bound of 4 would fail now and then);
    the rms of the six designs resampled from them (each from its own 40) exceeded 1.4
    in 4e-5 of 1e6 draws and 1.5 in none. |t_14| > 6.8 has
    probability 8.6e-6, 4.6e-4 for the 54. A start fails with a step at max_iter about
    once in 5000 trajectories: two in one design of these 96, about 1e-6."""
    a, b, z = _vanishing_second_z(start_seed)
    assert (a["starts_ok"] >= 7).all() and (b["starts_ok"] >= 7).all()
    assert np.all(np.isfinite(z))
    assert np.sqrt(np.mean(z**2)) < 1.5 and np.abs(z).max() < 6.8, np.round(z, 2)
    assert not np.array_equal(a["severity_top"], b["severity_top"]), "two samples, not one trajectory twice"


def test_two_half_pendulums_started_together_move_as_one():
    """Two identical pendulums, each of half the first's mass ratio, cubic and linear
    stiffness and damping, started at the same angle and rate, stay together (they obey
    the same equation) and act on the piston exactly as the one pendulum they halve: over
    the first tenth of a cycle (several impacts) their angle and the piston's trajectory
    are the one-pendulum model's to rounding (1e-9 clearances and radians)."""
    drive = engine_drive(n_cycles=1)
    m = int(0.1 * drive.n_steps)
    p = params_dict(k_t=40.0, k_l=3.0, c_t=0.015)
    c = p["clearance"]
    start = [0.5 * c, -0.3 * c, 0.2, 0.01, -0.02, 3.0]
    one = run(p, drive, ONE_PENDULUM, initial=start, stride=1, tol=1e-10).history[0]
    assert np.sum(np.diff((np.abs(column(one, "e_t")[:m]) > c).astype(int)) == 1) >= 4
    two = pendulums(2)
    half = {k: 0.5 * p[k] for k in ("mass_ratio", "k_t", "k_l", "c_t")}
    both = run(pendulum_design(two, p, half, half), drive, two, initial=np.array(start)[[0, 1, 2, 2, 3, 4, 5, 5]],
               stride=1, tol=1e-10).history[0]  # fmt: skip
    np.testing.assert_allclose(column(both, "gamma_1", two), column(both, "gamma_2", two), rtol=0, atol=1e-12)
    for name, scale in (("e_t", c), ("e_b", c), ("gamma", 1.0)):
        mine = column(both, name if name != "gamma" else "gamma_1", two)[:m]
        np.testing.assert_allclose(mine, column(one, name)[:m], rtol=0, atol=1e-9 * scale, err_msg=name)
