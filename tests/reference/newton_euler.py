"""An independent derivation of the piston-pendulum equations of motion (MODEL.md §4),
used to check the kernels. It imports nothing from pistonnes.

Newton-Euler body by body, with the internal forces as unknowns, solved as one linear
system. Bodies and free-body diagrams (x lateral, + toward the thrust side; y up the
axis; moments clockwise-positive, M = r_y F_x - r_x F_y):

- piston (m_pis, I_pis about its CG): gas force (0, -F_G) on the axis, gravity, corner
  contact forces F_t (skirt top) and F_b (skirt bottom), the pin's reaction -R at the
  pin, the absorber moment +M_t;
- pin (m_pin, a point): R from the piston, the rod's compression P (sin phi, cos phi),
  -S from the pendulum's link, gravity;
- pendulum: point mass m_t on a massless link of length L_t hanging from the pin; the
  link carries S to the mass and the spring/damper moment -M_t; the mass feels gravity.

Small piston tilt as in the model: lateral offsets of the piston points follow the
straight skirt, e(s) = e_t + (e_b - e_t) s / L at distance s below the skirt top, and
the axial forces act with the static offsets C_p, C_g only. The crank fixes the pin's
axial acceleration y_dd; P is whatever keeps it so.

Unknowns x = (e_t_dd, e_b_dd, gamma_dd, R_x, R_y, S_x, S_y, P); for the 2-DOF piston
(no pendulum) x = (e_t_dd, e_b_dd, R_x, R_y, P). :func:`accelerations_pendulums` draws
the same diagrams for any number of pendulums on the pin, each on its own link.
"""

from __future__ import annotations

import numpy as np


def corner_loads(e, e_d, clearance, k_H, zeta_H, m_eq):
    """Loads [N] at the thrust (+) and anti-thrust (-) walls for a skirt end at e [m]."""

    def load(delta, delta_d):
        if delta <= 0:
            return 0.0
        c_H = 2.0 * zeta_H * np.sqrt(1.5 * k_H * np.sqrt(delta) * m_eq)
        return max(0.0, k_H * delta**1.5 + c_H * delta_d)

    thrust = load(e - clearance, e_d)
    anti = load(-e - clearance, -e_d)
    return thrust, anti


def accelerations(q, qd, y_dd, tan_phi, F_G, g, p, absorber=True):
    """q_dd for state q = (e_t, e_b, gamma), qd its rates; p: dict of parameters (SI).

    Returns (q_dd [3], (W_top, W_bottom) [N])."""
    m_pis, m_pin, I, a, b, L = p["m_pis"], p["m_pin"], p["I_pis"], p["a"], p["b"], p["L"]
    C_p, C_g = p["C_p"], p["C_g"]
    e_t, e_b, gam = q
    ed_t, ed_b, gd = qd
    m_eq = m_pis + m_pin
    tT, tA = corner_loads(e_t, ed_t, p["clearance"], p["k_H"], p["zeta_H"], m_eq)
    bT, bA = corner_loads(e_b, ed_b, p["clearance"], p["k_H"], p["zeta_H"], m_eq)
    F_t, F_b = tA - tT, bA - bT  # the wall pushes the piston back
    sin_phi = tan_phi / np.sqrt(1.0 + tan_phi**2)
    cos_phi = 1.0 / np.sqrt(1.0 + tan_phi**2)

    # accelerations of piston points as linear maps of (e_t_dd, e_b_dd)
    cg = np.array([1.0 - b / L, b / L])  # CG lateral
    pin = np.array([1.0 - a / L, a / L])  # pin lateral
    tilt = np.array([1.0, -1.0]) / L  # beta_dd

    n = 8 if absorber else 5
    A = np.zeros((n, n))
    rhs = np.zeros(n)
    iR = 3 if absorber else 2  # column of R_x; then R_y, (S_x, S_y), P
    iP = n - 1
    row = 0

    # piston, x: m_pis e_cg_dd = -R_x + F_t + F_b
    A[row, :2] = m_pis * cg
    A[row, iR] = 1.0
    rhs[row] = F_t + F_b
    row += 1
    # piston, y: m_pis y_dd = -R_y - F_G - m_pis g
    A[row, iR + 1] = 1.0
    rhs[row] = -F_G - m_pis * (y_dd + g)
    row += 1
    # piston, rotation about its CG. Positions from the CG: pin (C_p - C_g, b - a),
    # skirt top (., b), skirt bottom (., b - L), gas on the axis (-C_g, .).
    # I beta_dd = (b - a)(-R_x) - (C_p - C_g)(-R_y) + b F_t + (b - L) F_b - C_g F_G + M_t
    if absorber:
        rel = gam - (e_t - e_b) / L
        rel_d = gd - (ed_t - ed_b) / L
        M_t = p["k_t"] * rel**3 + p["k_l"] * rel + p["c_t"] * rel_d
    else:
        M_t = 0.0
    A[row, :2] = I * tilt
    A[row, iR] = b - a
    A[row, iR + 1] = -(C_p - C_g)
    rhs[row] = b * F_t + (b - L) * F_b - C_g * F_G + M_t
    row += 1
    # pin, x: m_pin e_pin_dd = R_x + P sin_phi - S_x
    A[row, :2] = m_pin * pin
    A[row, iR] = -1.0
    A[row, iP] = -sin_phi
    if absorber:
        A[row, 5] = 1.0
    row += 1
    # pin, y: m_pin y_dd = R_y + P cos_phi - S_y - m_pin g
    A[row, iR + 1] = -1.0
    A[row, iP] = -cos_phi
    if absorber:
        A[row, 6] = 1.0
    rhs[row] = -m_pin * (y_dd + g)
    row += 1

    if absorber:
        m_t = p["mass_ratio"] * m_eq
        L_t = p["L_t"]
        s, c = np.sin(gam), np.cos(gam)
        # mass at (e_pin - L_t sin gamma, y - L_t cos gamma):
        # x_dd = e_pin_dd - L_t cos gamma gamma_dd + L_t sin gamma gamma_d^2
        # y_dd_t = y_dd + L_t sin gamma gamma_dd + L_t cos gamma gamma_d^2
        # pendulum, x: m_t x_dd = S_x
        A[row, :2] = m_t * pin
        A[row, 2] = -m_t * L_t * c
        A[row, 5] = -1.0
        rhs[row] = -m_t * L_t * s * gd**2
        row += 1
        # pendulum, y: m_t y_dd_t = S_y - m_t g
        A[row, 2] = m_t * L_t * s
        A[row, 6] = -1.0
        rhs[row] = -m_t * (y_dd + g) - m_t * L_t * c * gd**2
        row += 1
        # massless link, moments about the pin: the mass pulls on it with -S at
        # (-L_t sin gamma, -L_t cos gamma), the spring with -M_t: L_t cos S_x - L_t sin S_y = M_t
        A[row, 5] = L_t * c
        A[row, 6] = -L_t * s
        rhs[row] = M_t
        row += 1

    x = np.linalg.solve(A, rhs)
    q_dd = np.array([x[0], x[1], x[2] if absorber else 0.0])
    return q_dd, (max(tT, tA), max(bT, bA))


def accelerations_pendulums(q, qd, y_dd, tan_phi, F_G, g, p, pendulums):
    """q_dd for n pendulums on the pin: q = (e_t, e_b, gamma_1 .. gamma_n), qd its
    rates; p: the piston's parameters (SI), pendulums: one dict per pendulum
    (mass_ratio, L_t, k_t, k_l, c_t). Returns (q_dd [2 + n], (W_top, W_bottom) [N]).

    The same free-body diagrams as :func:`accelerations`, with one pendulum per entry:
    each is a point mass m_j = mass_ratio_j (m_pis + m_pin) on its own massless link of
    length L_j from the pin, which carries S_j from the pin to the mass and the moment
    -M_j of its own spring and damper (M_j = k_t,j r^3 + k_l,j r + c_t,j r_dot, r =
    gamma_j - beta) to the piston as +M_j. The pin feels -S_j from every link. Unknowns
    x = (e_t_dd, e_b_dd, gamma_1_dd .. gamma_n_dd, R_x, R_y, S_1x, S_1y, .., S_nx, S_ny, P).
    """
    m_pis, m_pin, I, a, b, L = p["m_pis"], p["m_pin"], p["I_pis"], p["a"], p["b"], p["L"]
    C_p, C_g = p["C_p"], p["C_g"]
    n = len(pendulums)
    e_t, e_b = q[0], q[1]
    ed_t, ed_b = qd[0], qd[1]
    m_eq = m_pis + m_pin
    tT, tA = corner_loads(e_t, ed_t, p["clearance"], p["k_H"], p["zeta_H"], m_eq)
    bT, bA = corner_loads(e_b, ed_b, p["clearance"], p["k_H"], p["zeta_H"], m_eq)
    F_t, F_b = tA - tT, bA - bT
    sin_phi = tan_phi / np.sqrt(1.0 + tan_phi**2)
    cos_phi = 1.0 / np.sqrt(1.0 + tan_phi**2)
    cg = np.array([1.0 - b / L, b / L])
    pin = np.array([1.0 - a / L, a / L])
    tilt = np.array([1.0, -1.0]) / L
    beta, beta_d = (e_t - e_b) / L, (ed_t - ed_b) / L

    size = 5 + 3 * n
    iR = 2 + n  # R_x, then R_y
    iS = iR + 2  # S_jx at iS + 2 j, S_jy at iS + 2 j + 1
    iP = size - 1
    A = np.zeros((size, size))
    rhs = np.zeros(size)
    moments = []
    for j, pend in enumerate(pendulums):
        rel, rel_d = q[2 + j] - beta, qd[2 + j] - beta_d
        moments.append(pend["k_t"] * rel**3 + pend["k_l"] * rel + pend["c_t"] * rel_d)

    # piston, x: m_pis e_cg_dd = -R_x + F_t + F_b
    A[0, :2] = m_pis * cg
    A[0, iR] = 1.0
    rhs[0] = F_t + F_b
    # piston, y: m_pis y_dd = -R_y - F_G - m_pis g
    A[1, iR + 1] = 1.0
    rhs[1] = -F_G - m_pis * (y_dd + g)
    # piston, rotation about its CG: every link's moment acts on it
    A[2, :2] = I * tilt
    A[2, iR] = b - a
    A[2, iR + 1] = -(C_p - C_g)
    rhs[2] = b * F_t + (b - L) * F_b - C_g * F_G + sum(moments)
    # pin, x and y: m_pin e_pin_dd = R_x + P sin_phi - sum S_jx; m_pin y_dd = R_y + P cos_phi - sum S_jy - m_pin g
    A[3, :2] = m_pin * pin
    A[3, iR] = -1.0
    A[3, iP] = -sin_phi
    A[4, iR + 1] = -1.0
    A[4, iP] = -cos_phi
    rhs[4] = -m_pin * (y_dd + g)
    for j in range(n):
        A[3, iS + 2 * j] = 1.0
        A[4, iS + 2 * j + 1] = 1.0
    for j, pend in enumerate(pendulums):
        m_j, L_j = pend["mass_ratio"] * m_eq, pend["L_t"]
        s, c, gd = np.sin(q[2 + j]), np.cos(q[2 + j]), qd[2 + j]
        row = 5 + 3 * j
        # mass at (e_pin - L_j sin gamma_j, y - L_j cos gamma_j): m_j x_dd = S_jx, m_j y_dd_j = S_jy - m_j g
        A[row, :2] = m_j * pin
        A[row, 2 + j] = -m_j * L_j * c
        A[row, iS + 2 * j] = -1.0
        rhs[row] = -m_j * L_j * s * gd**2
        A[row + 1, 2 + j] = m_j * L_j * s
        A[row + 1, iS + 2 * j + 1] = -1.0
        rhs[row + 1] = -m_j * (y_dd + g) - m_j * L_j * c * gd**2
        # its massless link, moments about the pin: L_j cos S_jx - L_j sin S_jy = M_j
        A[row + 2, iS + 2 * j] = L_j * c
        A[row + 2, iS + 2 * j + 1] = -L_j * s
        rhs[row + 2] = moments[j]
    x = np.linalg.solve(A, rhs)
    return x[: 2 + n], (max(tT, tA), max(bT, bA))
