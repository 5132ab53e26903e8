"""MODEL.md §7 items 2 and 3: a single Hertz impact against its closed-form solution, and
conservation of energy when nothing dissipates, with one pendulum and with two."""

import numpy as np
import pytest

from pistonnes.model.layout import BASELINE, ONE_PENDULUM, S_MAXITER_STEPS, pendulums

from .helpers import column, constant_drive, params_dict, pendulum_design, run

G = 9.81


def test_single_hertz_impact_matches_closed_form():
    """With no crank motion, no gas, m_pin = 0 and b = L/2, a piston thrown sideways at
    v0 translates without tilting into two parallel Hertz contacts: its largest
    penetration is (5 m v0^2 / (8 k_H))^(2/5), the contact lasts 2.943 delta_max / v0, and
    without damping it leaves at -v0."""
    m, v0, c = 0.3, 0.2, 18e-6
    p = params_dict(m_pis=m, m_pin=0.0, b=0.02, L=0.04, zeta_H=0.0)
    delta_max = (5 * m * v0**2 / (8 * p["k_H"])) ** 0.4
    t_contact = 2.943 * delta_max / v0
    dt = 1e-7
    n = int(2 * t_contact / dt)
    res = run(p, constant_drive(n, dt), BASELINE, initial=[c, c, 0, v0, v0, 0], stride=1, tol=1e-12, atol=0.0)
    h = res.history[0]
    e_t, e_b = column(h, "e_t"), column(h, "e_b")
    pen = e_t - c
    inside = np.flatnonzero(pen > 0)
    j = inside[-1]
    t_exit = (j + pen[j] / (pen[j] - pen[j + 1])) * dt  # crossing back through delta = 0
    assert np.all(np.diff(inside) == 1), "one contact, no bounce"
    assert pen.max() == pytest.approx(delta_max, rel=1e-4)
    assert t_exit == pytest.approx(t_contact, rel=5e-4)  # 2.943 is itself rounded (2.9432)
    assert column(h, "e_t_d")[-1] == pytest.approx(-v0, rel=1e-5)
    assert np.abs(e_t - e_b).max() < 1e-9 * c, "pure translation"


def mechanical_energy(h: np.ndarray, p: dict) -> np.ndarray:
    """Kinetic energy of piston, pin and pendulum plus the potentials of the contacts,
    the torsional spring and gravity on the pendulum [J], with the crank locked."""
    e_t, e_b, g = column(h, "e_t"), column(h, "e_b"), column(h, "gamma")
    v_t, v_b, v_g = column(h, "e_t_d"), column(h, "e_b_d"), column(h, "gamma_d")
    L, a, b, L_t = p["L"], p["a"], p["b"], p["L_t"]
    m_t = p["mass_ratio"] * (p["m_pis"] + p["m_pin"])
    v_cg = (1 - b / L) * v_t + (b / L) * v_b
    v_pin = (1 - a / L) * v_t + (a / L) * v_b
    beta_d = (v_t - v_b) / L
    vx, vy = v_pin - L_t * np.cos(g) * v_g, L_t * np.sin(g) * v_g
    kinetic = (
        0.5 * p["m_pis"] * v_cg**2
        + 0.5 * p["I_pis"] * beta_d**2
        + 0.5 * p["m_pin"] * v_pin**2
        + 0.5 * m_t * (vx**2 + vy**2)
    )

    def hertz(e):
        d = np.maximum(np.abs(e) - p["clearance"], 0.0)
        return 0.4 * p["k_H"] * d**2.5

    rel = g - (e_t - e_b) / L
    potential = hertz(e_t) + hertz(e_b) + p["k_t"] * rel**4 / 4 + p["k_l"] * rel**2 / 2 - m_t * G * L_t * np.cos(g)
    return kinetic + potential


def test_energy_is_conserved_without_dissipation():
    """Crank locked at theta = 0, no gas, no contact or absorber damping, contacts and
    cubic spring active: the total energy stays constant over 0.2 s and over a thousand
    contact onsets, to the integrator's O(h^2) accuracy: a step four times smaller
    makes the largest deviation about sixteen times smaller. (The largest deviation
    belongs to one trajectory of a non-periodic response, which any change of rounding
    redraws, so the order is read over a factor four in h, not two.)"""
    p = params_dict(zeta_H=0.0, c_t=0.0, k_t=65.0, k_l=2.0)
    m_t = p["mass_ratio"] * (p["m_pis"] + p["m_pin"])
    deviations = []
    for dt in (2e-6, 5e-7):
        n = int(0.2 / dt)
        res = run(
            p,
            constant_drive(n, dt, A=G),
            ONE_PENDULUM,
            initial=[0, 0, 0.3, 0.25, -0.15, 0],
            stride=1,
            tol=1e-12,
            atol=0.0,
            max_iter=50,
        )
        assert res.flags[0] == 0 and res.stats[0, S_MAXITER_STEPS] == 0
        h = res.history[0]
        energy = mechanical_energy(h, p)
        scale = energy[0] + m_t * G * p["L_t"]  # energy above the lowest potential
        onsets = sum(np.sum(np.diff((np.abs(column(h, e)) > p["clearance"]).astype(int)) == 1) for e in ("e_t", "e_b"))
        assert onsets > 1000
        deviations.append(np.abs(energy - energy[0]).max() / scale)
    assert deviations[1] < 1e-5
    assert deviations[0] / deviations[1] > 8.0


def mechanical_energy_pendulums(h: np.ndarray, p: dict, pendulums: list[dict], model) -> np.ndarray:
    """As mechanical_energy, for n pendulums on the pin, each with its own mass, link,
    spring and angle (history columns of ``model``)."""
    e_t, e_b = column(h, "e_t", model), column(h, "e_b", model)
    v_t, v_b = column(h, "e_t_d", model), column(h, "e_b_d", model)
    L, a, b = p["L"], p["a"], p["b"]
    v_cg = (1 - b / L) * v_t + (b / L) * v_b
    v_pin = (1 - a / L) * v_t + (a / L) * v_b
    beta, beta_d = (e_t - e_b) / L, (v_t - v_b) / L
    energy = 0.5 * p["m_pis"] * v_cg**2 + 0.5 * p["I_pis"] * beta_d**2 + 0.5 * p["m_pin"] * v_pin**2

    def hertz(e):
        d = np.maximum(np.abs(e) - p["clearance"], 0.0)
        return 0.4 * p["k_H"] * d**2.5

    energy = energy + hertz(e_t) + hertz(e_b)
    for j, pend in enumerate(pendulums, start=1):
        g, v_g = column(h, model.column("gamma", j), model), column(h, model.column("gamma_d", j), model)
        m_j, L_j = pend["mass_ratio"] * (p["m_pis"] + p["m_pin"]), pend["L_t"]
        vx, vy = v_pin - L_j * np.cos(g) * v_g, L_j * np.sin(g) * v_g
        rel = g - beta
        energy = energy + 0.5 * m_j * (vx**2 + vy**2) - m_j * G * L_j * np.cos(g)
        energy = energy + pend["k_t"] * rel**4 / 4 + pend["k_l"] * rel**2 / 2
    return energy


def test_energy_is_conserved_with_two_pendulums_without_dissipation():
    """Two pendulums of different mass, length and springs on the pin, crank locked at
    theta = 0, no gas, no contact or pendulum damping: the energy of piston, pin, both
    pendulums, both springs, gravity and the contacts stays constant over 0.2 s and
    hundreds of contact onsets to the integrator's O(h^2) accuracy (a step four times
    smaller, the largest deviation about sixteen times smaller), while the pendulums
    trade energy through the piston (neither one's own energy is constant)."""
    model = pendulums(2)
    base = params_dict(zeta_H=0.0)
    pends = [
        dict(mass_ratio=0.08, L_t=0.05, k_t=65.0, k_l=2.0, c_t=0.0),
        dict(mass_ratio=0.05, L_t=0.035, k_t=20.0, k_l=6.0, c_t=0.0),
    ]
    design = pendulum_design(model, base, *pends)
    m_eq = base["m_pis"] + base["m_pin"]
    floor = sum(p["mass_ratio"] * m_eq * G * p["L_t"] for p in pends)  # the lowest potential
    deviations = []
    for dt in (2e-6, 5e-7):
        n = int(0.2 / dt)
        res = run(
            design,
            constant_drive(n, dt, A=G),
            model,
            initial=[0, 0, 0.3, -0.2, 0.25, -0.15, 0, 4.0],
            stride=1,
            tol=1e-12,
            atol=0.0,
            max_iter=50,
        )
        assert res.flags[0] == 0 and res.stats[0, S_MAXITER_STEPS] == 0
        h = res.history[0]
        energy = mechanical_energy_pendulums(h, base, pends, model)
        scale = energy[0] + floor
        onsets = sum(
            np.sum(np.diff((np.abs(column(h, e, model)) > base["clearance"]).astype(int)) == 1) for e in ("e_t", "e_b")
        )
        assert onsets > 1000
        deviations.append(np.abs(energy - energy[0]).max() / scale)
        second = column(h, "gamma_2", model)
        own = 0.5 * pends[1]["mass_ratio"] * m_eq * (pends[1]["L_t"] * column(h, "gamma_d_2", model)) ** 2
        own = own - pends[1]["mass_ratio"] * m_eq * G * pends[1]["L_t"] * np.cos(second)
        assert np.ptp(own) > 1e-2 * scale, "the pendulums exchange energy"
    assert deviations[1] < 1e-5
    assert deviations[0] / deviations[1] > 8.0
