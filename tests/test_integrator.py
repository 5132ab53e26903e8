"""MODEL.md §7 items 4 and 6: the order of the Newmark scheme, and a short horizon
against a high-accuracy reference integrator (scipy's DOP853)."""

import dataclasses
import itertools

import numpy as np
from scipy.integrate import solve_ivp

from pistonnes.config import Config
from pistonnes.drive.angle_grid import periodic_interp
from pistonnes.drive.pressure import wiebe_pressure
from pistonnes.model.layout import ONE_PENDULUM

from .helpers import column, engine_drive, function_drive, params_dict, run
from .reference import newton_euler


def test_newmark_is_second_order_without_contact():
    """Without contact (clearance of 1 m) and under a smooth drive, halving the step
    cuts the error of the final state fourfold: average acceleration is second order."""
    w = 366.0
    fn = lambda t: (9.81 + 3000 * np.cos(w * t), 0.25 * np.sin(w * t), 8000 * (1 + np.cos(2 * w * t)))  # noqa: E731
    p = params_dict(clearance=1.0, k_l=3.0)
    horizon = 0.02
    finals = {}
    for dt in (2e-5, 1e-5, 5e-6, 2.5e-6 / 16):
        n = int(round(horizon / dt))
        res = run(p, function_drive(n, dt, fn), ONE_PENDULUM, stride=n, tol=1e-14, atol=0.0, max_iter=60)
        finals[dt] = res.history[0][-1, :3]
    ref = finals[2.5e-6 / 16]
    errors = [np.abs(finals[dt] - ref) for dt in (2e-5, 1e-5, 5e-6)]
    assert np.all(np.abs(ref) > 0.05), "the piston and pendulum really moved"
    for coarse, fine in itertools.pairwise(errors):
        np.testing.assert_allclose(coarse / fine, 4.0, rtol=0.05)


def constant_speed_config():
    cfg = Config()
    return dataclasses.replace(cfg, speed=dataclasses.replace(cfg.speed, model="constant"))


def reference_solution(cfg, p, horizon):
    """DOP853 at rtol 1e-10 on the Newton-Euler equations, the crank at constant speed
    (theta = -2 pi + omega t exactly) and the same Wiebe pressure table."""
    e = cfg.engine
    p_grid = wiebe_pressure(e, cfg.pressure, 0.0)
    w = cfg.speed.speed_rpm * 2 * np.pi / 60
    r, l, area = e.stroke / 2, e.conrod, np.pi * e.bore**2 / 4

    def rhs(t, x):
        th = -2 * np.pi + w * t
        s = r * np.sin(th) / l
        cos_phi = np.sqrt(1 - s * s)
        tan_phi = s / cos_phi
        y2 = -r * np.cos(th) + r * np.sin(th) * tan_phi - r * r * np.cos(th) ** 2 / (l * cos_phi**3)
        F_G = (periodic_interp(np.rad2deg(th), p_grid) - 1e5) * area
        q_dd, _ = newton_euler.accelerations(x[:3], x[3:], y2 * w * w, tan_phi, F_G, e.g, p, True)
        return np.concatenate([x[3:], q_dd])

    return solve_ivp(rhs, (0, horizon), np.zeros(6), method="DOP853", rtol=1e-10, atol=1e-14, dense_output=True)


def test_short_horizon_matches_dop853_reference():
    """Over the first 2 ms of the default 3-DOF design (eight contact onsets, before the
    non-periodic response separates trajectories), the kernel at the default 5 us step
    stays within 1 % of the clearance of DOP853 at rtol 1e-10, and a 4x finer step
    comes at least 4x closer."""
    cfg = constant_speed_config()
    p = params_dict(cfg)
    horizon = 0.002
    sol = reference_solution(cfg, p, horizon)
    c = p["clearance"]
    errors = []
    for dt in (5e-6, 1.25e-6):
        n = int(round(horizon / dt))
        h = run(p, engine_drive(cfg, n_cycles=1, dt=dt), ONE_PENDULUM, stride=1, tol=1e-8).history[0][: n + 1]
        ref = sol.sol(np.arange(n + 1) * dt)
        onsets = sum(np.sum(np.diff((np.abs(ref[k]) > c).astype(int)) == 1) for k in (0, 1))
        assert onsets >= 6
        errors.append(max(np.abs(column(h, "e_t") - ref[0]).max(), np.abs(column(h, "e_b") - ref[1]).max()) / c)
        gamma_err = np.abs(column(h, "gamma") - ref[2]).max() / np.abs(ref[2]).max()
        assert gamma_err < 1e-2
    assert errors[0] < 1e-2
    assert errors[1] < errors[0] / 4


def test_corrector_converges_through_stalling_contact_onsets():
    """At a contact onset c_H ~ delta^(1/4) has an unbounded slope, and plain fixed-point
    iteration can flip between touching and free without end: about one design in twenty
    of the seed's grid met such a step (the skirt 1e-13 m from the wall) once in 90,000
    steps. Bracketing and bisecting a stalled step converges it: over 120 designs the
    bracketing is exercised, and no step of any design ends at max_iter."""
    from pistonnes.model.layout import S_BRACKETED, S_MAXITER_STEPS
    from pistonnes.solver.runner import Batch, integrate

    from .helpers import params_array, solver

    cfg = Config()
    cfg = dataclasses.replace(cfg, speed=dataclasses.replace(cfg.speed, speed_rpm=3000.0))
    drive = engine_drive(cfg)
    designs = [params_dict(k_t=k, c_t=c) for k in np.linspace(10, 110, 12) for c in np.linspace(0.0, 0.045, 10)]
    res = integrate(Batch(params_array(*designs), np.zeros(len(designs), int), (drive,)), solver(), ONE_PENDULUM, "cpu")
    assert res.stats[:, S_BRACKETED].sum() >= 1, "the bracketing branch was exercised"
    assert res.stats[:, S_MAXITER_STEPS].sum() == 0, "no step ended at max_iter"
