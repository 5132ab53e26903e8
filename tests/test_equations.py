"""MODEL.md §7 item 1: the kernel's equations of motion against an independent
Newton-Euler derivation (tests/reference/newton_euler.py, which imports no pistonnes
code), at random states, drive values and designs, with contacts both open and closed:
the 2-DOF piston, one pendulum, and two and three pendulums on the pin."""

import numpy as np
import pytest

from pistonnes.model.layout import BASELINE, ONE_PENDULUM, pendulums
from pistonnes.solver.runner import evaluate_accelerations, model_row

from .helpers import params_array
from .reference import newton_euler


def random_cases(rng, n):
    designs, states, drives = [], [], []
    for _ in range(n):
        L = rng.uniform(0.03, 0.05)
        c = rng.uniform(10e-6, 30e-6)
        p = dict(
            m_pis=rng.uniform(0.2, 0.35),
            m_pin=rng.uniform(0.0, 0.08),
            I_pis=rng.uniform(1.5e-4, 3e-4),
            a=rng.uniform(0.3, 0.7) * L,
            b=rng.uniform(0.2, 0.6) * L,
            L=L,
            C_p=rng.uniform(-1e-3, 1e-3),
            C_g=rng.uniform(-1e-3, 1e-3),
            clearance=c,
            k_H=rng.uniform(6e10, 8e10),
            zeta_H=rng.uniform(0.0, 0.02),
            mass_ratio=rng.uniform(0.05, 0.2),
            L_t=rng.uniform(0.04, 0.06),
            k_t=rng.uniform(10, 110),
            k_l=rng.uniform(0, 5),
            c_t=rng.uniform(0, 0.045),
            bore=0.096,
        )
        designs.append(p)
        states.append(
            [
                rng.uniform(-2, 2) * c,
                rng.uniform(-2, 2) * c,
                rng.uniform(-1, 1),
                rng.normal(0, 0.3),
                rng.normal(0, 0.3),
                rng.normal(0, 20),
            ]
        )
        drives.append([rng.uniform(-6000, 6000) + 9.81, rng.uniform(-0.32, 0.32), rng.uniform(-200, 40000)])
    return designs, np.array(states), np.array(drives)


@pytest.mark.parametrize("model", [BASELINE, ONE_PENDULUM], ids=["2dof", "3dof"])
def test_kernel_equations_of_motion_match_newton_euler(model):
    """M q_dd = f of MODEL.md §4 as coded in the kernel gives the same accelerations and
    corner loads as free-body diagrams of piston, pin and pendulum solved for the
    internal forces, to rounding, at 400 random states (about half with a skirt end in
    contact)."""
    absorber = model.absorbers > 0  # the reference's flag
    rng = np.random.default_rng(20261213 + model.absorbers)
    designs, states, drives = random_cases(rng, 400)
    got = evaluate_accelerations(params_array(*designs), states, drives, model)
    want = np.zeros_like(got)
    for i, p in enumerate(designs):
        qdd, (W_t, W_b) = newton_euler.accelerations(
            states[i, :3], states[i, 3:], drives[i, 0] - 9.81, drives[i, 1], drives[i, 2], 9.81, p, absorber
        )
        want[i, :3] = qdd
        want[i, 3:] = (W_t, W_b)
    in_contact = np.mean(
        (np.abs(states[:, 0]) > [p["clearance"] for p in designs])
        | (np.abs(states[:, 1]) > [p["clearance"] for p in designs])
    )
    assert 0.3 < in_contact < 0.9, "the sample must exercise both open and closed contacts"
    scale = np.abs(want).max(axis=0) + 1e-300
    np.testing.assert_allclose(got / scale, want / scale, rtol=0, atol=1e-11)
    if not absorber:
        assert np.all(got[:, 2] == 0.0)


def random_pendulum_cases(rng, n_cases, n_pendulums):
    """Designs of n pendulums (each its own mass ratio, length, k_t, k_l, c_t), states
    with angles up to 1.5 rad either way and drive values, as random_cases."""
    pistons, states, drives = random_cases(rng, n_cases)
    pendulums = [
        [
            dict(
                mass_ratio=rng.uniform(0.02, 0.12),
                L_t=rng.uniform(0.03, 0.06),
                k_t=rng.uniform(10, 110),
                k_l=rng.uniform(0, 5),
                c_t=rng.uniform(0, 0.045),
            )
            for _ in range(n_pendulums)
        ]
        for _ in range(n_cases)
    ]
    angles = rng.uniform(-1.5, 1.5, (n_cases, n_pendulums))
    rates = rng.normal(0, 20, (n_cases, n_pendulums))
    full = np.column_stack([states[:, :2], angles, states[:, 3:5], rates])
    return pistons, pendulums, full, drives


@pytest.mark.parametrize("n", [1, 2, 3])
def test_n_pendulum_equations_of_motion_match_newton_euler(n):
    """n pendulums on the pin, each with its own mass, length and spring, coupled to one
    another only through the pin: the kernel's closed-form elimination of the pendulum
    rows gives the accelerations and corner loads of free-body diagrams of piston, pin
    and every pendulum solved for the internal forces (an independent (5 + 3n)-square
    system), to rounding, at 300 random states."""
    model = pendulums(n)
    rng = np.random.default_rng(20261216 + n)
    pistons, pends, states, drives = random_pendulum_cases(rng, 300, n)
    params = np.array([model_row(model, p, pend, p["bore"]) for p, pend in zip(pistons, pends, strict=True)])
    got = evaluate_accelerations(params, states, drives, model)
    want = np.zeros_like(got)
    for i in range(len(pistons)):
        dofs = 2 + n
        qdd, loads = newton_euler.accelerations_pendulums(
            states[i, :dofs],
            states[i, dofs:],
            drives[i, 0] - 9.81,
            drives[i, 1],
            drives[i, 2],
            9.81,
            pistons[i],
            pends[i],
        )
        want[i, :dofs] = qdd
        want[i, dofs:] = loads
    assert np.abs(states[:, 2 : 2 + n]).max() > 1.0, "angles beyond the sin/cos reduction's threshold"
    scale = np.abs(want).max(axis=0) + 1e-300
    np.testing.assert_allclose(got / scale, want / scale, rtol=0, atol=1e-11)


def test_the_n_pendulum_reference_is_the_one_pendulum_reference_for_n_up_to_one():
    """The n-pendulum free-body diagrams with no pendulum and with one are those of the
    2-DOF and 3-DOF references (the same physics drawn twice), to rounding."""
    rng = np.random.default_rng(7)
    designs, states, drives = random_cases(rng, 50)
    for i, p in enumerate(designs):
        args = (drives[i, 0] - 9.81, drives[i, 1], drives[i, 2], 9.81)
        old0, loads0 = newton_euler.accelerations(states[i, :3], states[i, 3:], *args, p, False)
        new0, loads0n = newton_euler.accelerations_pendulums(states[i, [0, 1]], states[i, [3, 4]], *args, p, [])
        old1, loads1 = newton_euler.accelerations(states[i, :3], states[i, 3:], *args, p, True)
        new1, loads1n = newton_euler.accelerations_pendulums(states[i, :3], states[i, 3:], *args, p, [p])
        np.testing.assert_allclose(new0, old0[:2], rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(new1, old1, rtol=1e-10, atol=1e-9)
        assert loads0 == loads0n and loads1 == loads1n
