"""MODEL.md §7 item 5: the absorber's limits. A vanishing absorber gives back the 2-DOF
piston; a very stiff one behaves as a mass rigidly attached to the piston."""

import itertools

import numpy as np

from pistonnes.layout import S_MAXITER_STEPS

from .helpers import column, engine_drive, function_drive, params_dict, run


def test_vanishing_absorber_reproduces_the_2dof_piston():
    """A geometrically similar absorber of mass ratio mu (stiffness and damping scaled
    with mu) perturbs the 2-DOF trajectory by O(mu): over the first tenth of a cycle
    (several impacts) the difference falls tenfold per decade of mu and is below
    1e-5 clearances at mu = 1e-6."""
    drive = engine_drive(n_cycles=1)
    m = int(0.1 * drive.n_steps)
    base = params_dict()
    c = base["clearance"]
    e_2dof = column(run(base, drive, False, stride=1, tol=1e-10).history[0], "e_t")[:m]
    onsets = np.sum(np.diff((np.abs(e_2dof) > c).astype(int)) == 1)
    assert onsets >= 4
    diffs = []
    for mu in (1e-4, 1e-5, 1e-6):
        s = mu / base["mass_ratio"]
        p = params_dict(mass_ratio=mu, k_t=base["k_t"] * s, c_t=base["c_t"] * s)
        res = run(p, drive, True, stride=1, tol=1e-10)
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
    rigid = run(rigid_equivalent(base), drive, False, stride=1, tol=1e-10)
    e_rigid = column(rigid.history[0], "e_t")
    assert np.sum(np.diff((np.abs(e_rigid) > c).astype(int)) == 1) >= 3
    diffs = []
    for k_l in (1e6, 1e7):
        c_t = 2 * np.sqrt(k_l * m_t * base["L_t"] ** 2)
        res = run(params_dict(k_t=0.0, k_l=k_l, c_t=c_t), drive, True, stride=1, tol=1e-10, max_iter=100)
        assert res.flags[0] == 0 and res.stats[0, S_MAXITER_STEPS] == 0
        diffs.append(np.abs(column(res.history[0], "e_t") - e_rigid).max() / c)
    assert diffs[1] < 2e-2
    assert diffs[0] / diffs[1] > 5
