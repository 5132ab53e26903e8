"""Cylinder pressure over one cycle, tabulated on the crank-angle grid [Pa] (MODEL.md §3).

``wiebe``: single-zone closed cycle from inlet closing (IVC) to exhaust opening (EVO),
    dp/dtheta = -kappa p/V dV/dtheta + (kappa - 1)/V dQ/dtheta,  Q = Q_tot x_b,
    x_b = 1 - exp(-a_w ((theta - theta_soc)/Delta theta)^(m_w + 1)),
  integrated with classical RK4 on the grid. Outside the closed cycle the pressure is
  made of smooth (half-cosine) blends between constant levels, a choice MODEL.md leaves
  open and docs/model.md records: intake level -> p_ivc between intake BDC (-180 deg)
  and IVC; p(EVO) -> exhaust level between EVO and the end of blow-down; exhaust ->
  intake level across gas-exchange TDC (+-360 deg), over +-``gas_exchange_deg``.
``trace``: measured tables, one per mean speed, Lagrange-interpolated across speed.
"""

from __future__ import annotations

import numpy as np

from pistonnes.config import Engine, Pressure
from pistonnes.drive import exact_math
from pistonnes.drive.angle_grid import interpolate_traces, theta_grid_deg
from pistonnes.drive.kinematics import crank_kinematics, piston_area

BAR = 1.0e5  # Pa


def _blend(x):
    """Half-cosine ramp from 0 at x <= 0 to 1 at x >= 1."""
    x = np.clip(x, 0.0, 1.0)
    return 0.5 * (1.0 - exact_math.cos(np.pi * x))


def cylinder_volume(theta, engine: Engine, pin_offset: float):
    """V(theta) = V_c + (pi B^2/4)(r + l - y) [m^3] and dV/dtheta [m^3/rad]."""
    r = 0.5 * engine.stroke
    kin = crank_kinematics(theta, r, engine.conrod, engine.crank_offset, pin_offset)
    area = piston_area(engine.bore)
    v_clearance = area * engine.stroke / (engine.compression_ratio - 1.0)
    return v_clearance + area * (r + engine.conrod - kin.y), -area * kin.y1


def wiebe_pressure(engine: Engine, pressure: Pressure, pin_offset: float) -> np.ndarray:
    """Pressure [Pa] on the crank-angle grid, from the single-zone Wiebe model."""
    deg = theta_grid_deg()
    p = np.empty_like(deg)
    pr = pressure
    delta = np.deg2rad(pr.burn_deg)

    i_ivc = int(np.searchsorted(deg, pr.ivc_deg))
    i_evo = int(np.searchsorted(deg, pr.evo_deg))
    th = np.deg2rad(deg[i_ivc : i_evo + 1])
    h = th[1] - th[0]
    mid = th[:-1] + 0.5 * h

    def coefficients(at):
        # dp/dtheta = -A(theta) p + B(theta), linear in p
        vol, dvol = cylinder_volume(at, engine, pin_offset)
        x = np.maximum(at - np.deg2rad(pr.soc_deg), 0.0) / delta
        # exact_math, not numpy's exp and power: the same bits on any host (its docstring)
        x_m = exact_math.power(x, pr.wiebe_m)
        dxb = pr.wiebe_a * (pr.wiebe_m + 1.0) / delta * x_m * exact_math.exp(-pr.wiebe_a * (x_m * x))
        return pr.kappa * dvol / vol, (pr.kappa - 1.0) / vol * pr.q_total * dxb

    a0, b0 = coefficients(th)
    am, bm = coefficients(mid)
    y = pr.p_ivc_bar * BAR
    p[i_ivc] = y
    for i in range(len(th) - 1):
        k1 = -a0[i] * y + b0[i]
        k2 = -am[i] * (y + 0.5 * h * k1) + bm[i]
        k3 = -am[i] * (y + 0.5 * h * k2) + bm[i]
        k4 = -a0[i + 1] * (y + h * k3) + b0[i + 1]
        y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        p[i_ivc + i + 1] = y
    p_evo = p[i_evo]

    p_in, p_ex, p_ivc = pr.p_intake_bar * BAR, pr.p_exhaust_bar * BAR, pr.p_ivc_bar * BAR
    gx = pr.gas_exchange_deg
    before = deg < deg[i_ivc]
    # intake stroke, then the rise to p_ivc between BDC and IVC
    ramp_in = _blend((deg + 180.0) / max(pr.ivc_deg + 180.0, 1e-12))
    p[before] = (p_in + (p_ivc - p_in) * ramp_in)[before]
    after = deg > deg[i_evo]
    ramp_bd = _blend((deg - pr.evo_deg) / max(pr.blowdown_end_deg - pr.evo_deg, 1e-12))
    p[after] = (p_evo + (p_ex - p_evo) * ramp_bd)[after]
    if gx > 0:
        # exhaust -> intake across gas-exchange TDC (+360 deg is the same as -360 deg)
        lead = deg > 360.0 - gx
        p[lead] = p_ex + (p_in - p_ex) * _blend((deg[lead] - (360.0 - gx)) / (2 * gx))
        trail = deg < -360.0 + gx
        p[trail] = p_ex + (p_in - p_ex) * _blend((deg[trail] + 360.0 + gx) / (2 * gx))
    else:
        p[-1] = p[0]
    return p


def trace_pressure(traces: dict[float, tuple[np.ndarray, np.ndarray]], speed_rpm: float) -> np.ndarray:
    """Pressure [Pa] on the grid from measured traces {speed_rpm: (theta_deg, p_pa)},
    Lagrange-interpolated across mean speed."""
    return interpolate_traces(traces, speed_rpm, "[pressure] trace")
